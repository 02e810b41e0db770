"""The generator's public surface: what other packages (the closed loop, the research harness, the scripts) may
use of it. Everything else in ``synth`` is its own and may change. Each name is imported on first use, so
importing this module loads none of them."""

from __future__ import annotations

from posecore.lazy import lazy_exports

_EXPORTS = {
    # configuration types (the closed loop's run config embeds the generator's DMP and robot sections)
    "DatasetConfig": "synth.config",
    "DmpConfig": "synth.config",
    "RobotConfig": "synth.config",
    # exact ground truth of an instance from a render (masks, visible fraction)
    "instance_ground_truth": "synth.groundtruth",
    "ray_norms": "synth.groundtruth",
    # camera and object motion, the Panda model
    "look_at": "synth.motion.camera_paths",
    "ObjectPath": "synth.motion.object_paths",
    "dmp_object_path": "synth.motion.object_paths",
    "FLANGE_FRAME": "synth.motion.robot",
    "N_ARM": "synth.motion.robot",
    "base_pose": "synth.motion.robot",
    "hand_eye_transform": "synth.motion.robot",
    "load_panda": "synth.motion.robot",
    "nominal_configuration": "synth.motion.robot",
    # the simulated estimator and its reports
    "Profile": "synth.measure.profile",
    "load_profile": "synth.measure.profile",
    "profile_names": "synth.measure.profile",
    "FrameInput": "synth.measure.simulator",
    "SceneSimulator": "synth.measure.simulator",
    "measure_dataset": "synth.measure.dataset",
    "REAL_COSYPOSE": "synth.measure.persistence",
    "persistence_report": "synth.measure.persistence",
    "load_error_tracks": "synth.measure.persistence",
    "wrong_report": "synth.measure.wrong_outputs",
    "instance_clusters": "synth.measure.wrong_outputs",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(_EXPORTS)
