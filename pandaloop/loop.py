"""The closed loop: Panda physics at 1 kHz, the hand camera, the per-frame estimator with its rate and latency,
the tracker, and the impedance controller whose reference comes from one of three sources:

- ``per_frame``: the newest estimate of the target label (highest score in its image), held until the next;
- ``per_frame_limited``: the per-frame baseline a user would write without a tracker: the estimates through a
  jump limiter and a low-pass (``robot.reference.JumpLimiter``), each new target reached by a smooth blend;
- ``tracker``: the tracker's prediction at ``t`` every tick (what ``RealtimeTracker.predict`` computes on its
  newest snapshot, taken ``TRACKER_UPDATE_S`` after each update, tabulated once per update by
  ``robot.reference.TrackerReference``; the update made in this process at that time, or by a
  ``RealtimeTracker`` worker: ``tracker_process``, the same states), the track of the target label chosen by
  :func:`robot.reference.select_index`, extrapolated while its predicted position uncertainty stays under
  ``tracker_hold_sigma_t`` (then held), each update's correction reached by a smooth blend
  (``reference_blend_s``; the tracker is updated when an estimate arrives, with the image's time and camera
  pose);
- ``ground_truth``: the object's true pose (the ideal reference).

:func:`build_scenario` draws everything a seed fixes (object path, distractors, hand-eye error) and checks the
config against the world (label, reach, view); :func:`run_variant` runs one closed loop and returns its record.
Each tick: encoders -> measured camera pose into the buffer; arrived estimates -> reference / tracker; control
-> torque, through libfranka's rate limiter and torque limits (``panda.limits``); a camera frame when due
(render, and every ``1 / estimator.rate_hz`` the estimator's input); step.
The encoder noise draws come from the seed's own stream, the estimator's from another, so the three variants
see the same random draws wherever they see the same images.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pandaloop.config import RobotRunConfig
from pandaloop.model import RobotVisual, build_physics, panda_arm
from pandaloop.perception import PoseBuffer, cover_at, intrinsics, phase_of, project, sheet_pose
from pandaloop.reference import Blend, JumpLimiter, TrackerReference, limit_rate, select_index
from posecore.errors import ConfigError, UserError
from posecore.geometry import invert, se3_exp
from poserender.placement import PlacementError, free_spot
from synth.config import RobotConfig
from synth.motion.camera_paths import look_at
from synth.motion.object_paths import ObjectPath, dmp_object_path
from synth.motion.robot import base_pose, hand_eye_transform, nominal_configuration

Progress = Callable[[int, int], None]
BLUR_PX = 2.0  # the target's image motion during the exposure above which the frame counts as blurred
PROFILE_FPS = 30.0  # the frame rate the estimator profiles' per-frame correlations were calibrated at


class LoopStopped(UserError):
    """The loop went unstable (a joint at its limit, the torque saturated): the record so far is kept."""


def resolve_label(text: str, key: str) -> int:
    """HOPE obj_id of a label given as a name or an id; ConfigError naming ``key`` otherwise."""
    from poserender.catalog import by_id, by_name

    try:
        return by_id(int(text)).obj_id if str(text).strip().isdigit() else by_name(text).obj_id
    except ValueError as exc:
        raise ConfigError(f"{key}: {exc}") from None


@dataclass
class Scenario:
    """What the three runs share (all drawn from the seed)."""

    cfg: RobotRunConfig
    target_id: int
    obj_ids: list[int]  # target first, then the distractors
    models: dict
    infos: dict
    path: ObjectPath
    T_wo_static: list[np.ndarray]  # distractors, resting on the table
    T_wb: np.ndarray
    T_fc: np.ndarray
    T_fc_measured: np.ndarray
    T_oc_des: np.ndarray  # camera in the object frame, kept constant
    q0: np.ndarray
    K: np.ndarray
    ext_T_wc: np.ndarray
    radius: float


def _robot_cfg(cfg: RobotRunConfig, camera_position: np.ndarray, look: np.ndarray) -> RobotConfig:
    p = cfg.panda
    return RobotConfig(base_xyz=p.base_xyz, base_yaw_deg=p.base_yaw_deg, camera_position=tuple(map(float,
                       camera_position)), look_at=tuple(map(float, look)), hand_eye_xyz=p.hand_eye_xyz)


def build_scenario(cfg: RobotRunConfig, source: str = "<config>") -> Scenario:
    """Draw the scenario from ``cfg.seed`` and check it: an unknown label, a hand pose the Panda cannot reach
    along the path (checked every second), a target outside the camera's view at the desired relative pose (so
    for the whole run) raise ConfigError."""
    from posebop.models import read_models_info
    from poserender.catalog import by_id
    from poserender.library import default_models_dir, load_models

    target_id = resolve_label(cfg.target.label, f"{source}: target.label")
    distractor_ids = [resolve_label(d, f"{source}: distractors") for d in cfg.distractors]
    obj_ids = [target_id] + distractor_ids
    models = load_models(None, obj_ids=sorted(set(obj_ids)))
    infos = read_models_info(default_models_dir() / "models_info.json")
    root = np.random.SeedSequence(cfg.seed)
    s_path, s_place, s_hand = (np.random.default_rng(s) for s in root.spawn(3))
    path = dmp_object_path(s_path, cfg.duration, cfg.target.workspace, cfg.target.dmp)
    T_wo0 = path.at(np.array([0.0]))[0][0]
    p_o0 = T_wo0[:3, 3]
    view = np.asarray(cfg.target.view_from, float)
    p_c0 = p_o0 + cfg.target.standoff * view / np.linalg.norm(view)
    try:
        aim = p_o0 + np.asarray(cfg.target.aim_offset, float)
        T_wc0 = look_at(p_c0, aim)
    except ValueError:
        raise ConfigError(f"{source}: target.view_from: must not be vertical (the camera's x axis is kept "
                          "horizontal)") from None
    T_oc_des = invert(T_wo0) @ T_wc0
    K = intrinsics(cfg.camera.width, cfg.camera.height, cfg.camera.fov_y_deg).K
    # the robot keeps T_co constant, so the target is in view for the whole run iff it is in view there
    verts = models[target_id].vertices
    uv = project(K, verts @ invert(T_oc_des)[:3, :3].T + invert(T_oc_des)[:3, 3])
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < cfg.camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cfg.camera.height)
    if not np.any(inside):
        raise ConfigError(f"{source}: target: object {models[target_id].name} is outside the hand camera's view "
                          "at the desired relative pose (target.standoff / target.view_from / target.aim_offset / "
                          "camera), i.e. for the whole run")
    T_fc = hand_eye_transform(cfg.panda.hand_eye_xyz)
    try:
        q0 = nominal_configuration(_robot_cfg(cfg, p_c0, aim), T_fc)
        for t in np.arange(1.0, cfg.duration + 1e-9, 1.0):
            T_wc = path.at(np.array([t]))[0][0] @ T_oc_des
            nominal_configuration(_robot_cfg(cfg, T_wc[:3, 3], T_wc[:3, 3] + T_wc[:3, 2]), T_fc)
    except ValueError as exc:
        raise ConfigError(f"{source}: target: the hand pose the controller would be asked for is out of reach: "
                          f"{exc}") from None
    d = np.concatenate([s_hand.normal(0.0, math.radians(cfg.panda.hand_eye_sigma_r_deg), 3),
                        s_hand.normal(0.0, cfg.panda.hand_eye_sigma_t, 3)])
    lo, hi = np.asarray(cfg.target.workspace, float)
    statics: list[np.ndarray] = []
    for oid in distractor_ids:
        hope = by_id(oid)
        try:  # a few cm of space between the resting objects
            xy = free_spot(s_place, lo[:2] - 0.1, hi[:2] + 0.1, [T[:2, 3] for T in statics], 0.13)
        except PlacementError as exc:
            raise ConfigError(f"{source}: distractors: {exc}") from None
        yaw = s_place.uniform(-math.pi, math.pi)
        T = np.eye(4)
        T[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
        T[:3, 3] = [xy[0], xy[1], hope.rest_height(np.eye(3))]
        statics.append(T)
    T_wb = base_pose(_robot_cfg(cfg, p_c0, p_o0))
    centre = 0.5 * (T_wb[:3, 3] + 0.5 * (lo + hi))
    ext_T_wc = look_at(np.asarray(cfg.camera.external_position, float), centre + [0.0, 0.0, 0.25])
    return Scenario(cfg, target_id, obj_ids, models, infos, path, statics, T_wb, T_fc, T_fc @ se3_exp(d),
                    T_oc_des, q0, K, ext_T_wc, float(infos[target_id].bounding_sphere_radius))


@dataclass
class Record:
    """One closed-loop run. Per tick (1 kHz): ``t``, joints ``q`` / ``qd`` (rad, rad/s), commanded torque
    ``tau`` (N m, clipped), flange pose ``T_wf`` (4x4), flange twist (world ``[v; omega]``), reference object
    pose ``T_wo_ref`` and ``ref_valid``, true object pose ``T_wo_gt``, true camera ``T_wc``, the scripted cover,
    the relative-pose error (``err_t`` m, ``err_r`` rad) of ``T_oc`` against the desired one. Per estimate
    (list of dicts): image time, arrival time, detections. Per camera frame: time and the target's visible
    fraction (estimator frames only; NaN otherwise)."""

    variant: str
    ticks: dict = field(default_factory=dict)
    estimates: list = field(default_factory=list)
    frames: dict = field(default_factory=dict)
    tracker: dict = field(default_factory=dict)
    stopped: str | None = None
    wall_s: float = 0.0
    sim_s: float = 0.0


def _frame_input(sc: Scenario, renderer, built, T_wc: np.ndarray, T_wo: list[np.ndarray], rgb_depth, im_id: int,
                 twists_px: np.ndarray):
    """The estimator's input for one rendered image (``synth.measure.simulator.FrameInput``)."""
    from synth.groundtruth import instance_ground_truth, ray_norms
    from synth.measure.simulator import FrameInput

    cfg = sc.cfg.camera
    _, depth = rgb_depth
    scene_dist = depth * ray_norms(sc.K, cfg.width, cfg.height)
    T_cw = invert(T_wc)
    T_co, visib, px, trunc, bbox = [], [], [], [], []
    for i, oid in enumerate(sc.obj_ids):
        Tco = T_cw @ T_wo[i]
        g = instance_ground_truth(renderer, built.data, built.object_geoms[i], sc.models[oid].vertices, Tco,
                                  depth, sc.K, scene_dist)
        T_co.append(Tco)
        visib.append(g.info.visib_fract)
        px.append(g.info.px_count_visib)
        trunc.append(1.0 - g.info.px_count_valid / max(g.info.px_count_all, 1))
        bbox.append(g.info.bbox_visib)
    speed = np.asarray(twists_px) * cfg.exposure_s
    return FrameInput(im_id=im_id, T_co=np.array(T_co), obj_ids=np.array(sc.obj_ids, dtype=np.int64),
                      visib=np.array(visib, float), px=np.array(px, float), trunc=np.array(trunc, float),
                      bbox=np.array(bbox, dtype=np.int64).reshape(-1, 4), speed_px=speed,
                      blurred=bool(speed[0] > BLUR_PX), K=sc.K, width=cfg.width, height=cfg.height)


def estimator_profile(cfg: RobotRunConfig):
    """The estimator profile with its per-frame detection correlation (calibrated on 30 fps video) turned into
    the correlation between two calls ``1 / estimator.rate_hz`` apart: ``rho ** (30 / rate)``, so that misses
    last as long in seconds as in the datasets. Errors follow the view (``temporal.process: view``), not the
    clock, and need no such change."""
    from synth.measure.profile import load_profile

    base = load_profile(cfg.estimator.profile)
    rho = base.detection.correlation ** (PROFILE_FPS / cfg.estimator.rate_hz)
    return load_profile(cfg.estimator.profile, [f"detection.correlation={rho:.6g}"])


TRACKER_UPDATE_S = 0.01  # simulated time the tracker's update may take before its state is used: 10 ms, the
# p99 of RealtimeTracker's update (BENCHMARKS.md); the loop sends the update when an estimate arrives, runs the
# physics on, and takes the worker's snapshot at this fixed delay, so that runs stay deterministic while the
# worker computes on the other core (waiting at once for it cost the 1 kHz loop the worker's whole update)


def select_track(tracks, obj_id: int, followed: int | None, t: float = 0.0):
    """The reference track of label ``obj_id`` among ``tracks`` (``TrackState``s) by
    :func:`robot.reference.select_index`'s rule; None when the label has none."""
    label = [tr for tr in tracks if tr.obj_id == obj_id]
    ids = [tr.track_id for tr in label]
    i = select_index([tr.valid for tr in label], [tr.score for tr in label], [tr.n_meas for tr in label],
                     [tr.t_last for tr in label], ids.index(followed) if followed in ids else None)
    return None if i is None else label[i]


def run_variant(sc: Scenario, variant: str, on_frame: Callable[[int, np.ndarray, np.ndarray, dict], None]
                | None = None, progress: Progress | None = None) -> Record:
    """One closed-loop run with the reference from ``variant``. ``on_frame(k, hand_rgb, external_rgb, info)`` is
    called for every camera frame (the video writer). A loop that goes unstable stops: the record so far is
    returned with ``stopped`` set."""
    import mujoco

    from poserender.renderer import OffscreenRenderer
    from poserender.scene import BoxSpec, BuiltScene, SceneSpec
    from synth.measure.simulator import SceneSimulator
    from tracker.types import Detection

    cfg = sc.cfg
    rate = cfg.controller.rate_hz
    dt = 1.0 / rate
    n = int(round(cfg.duration * rate))
    arm = panda_arm()
    phys = build_physics(sc.T_wb, rate, cfg.panda.armature, cfg.panda.joint_damping)
    data = mujoco.MjData(phys)
    data.qpos[:] = sc.q0
    mujoco.mj_forward(phys, data)
    from pandaloop.controller import ImpedanceController

    ctrl = ImpedanceController(arm, cfg.controller, sc.T_wb, sc.q0, cfg.panda.armature)
    cam = cfg.camera
    ext_K = intrinsics(cam.width, cam.height, 50.0).K
    visual = RobotVisual(sc.T_wb, sc.ext_T_wc, ext_K, (cam.width, cam.height))
    occ = cfg.occluder
    built = BuiltScene(SceneSpec(objects=[sc.models[i] for i in sc.obj_ids], K=sc.K, width=cam.width,
                                 height=cam.height, boxes=[BoxSpec((occ.size[0] / 2, occ.size[1] / 2, 0.001),
                                                                   tuple(occ.rgba))],
                                 background=((0.75, 0.8, 0.88), (0.35, 0.38, 0.45)), decorate=visual.decorate))
    visual.bind(built.model)
    hand_r = OffscreenRenderer(built.model, cam.width, cam.height)
    ext_r = OffscreenRenderer(built.model, cam.width, cam.height, main_cam="external", crop_cam="external")
    profile = estimator_profile(cfg)
    root = np.random.SeedSequence(cfg.seed)
    s_enc, s_est = (np.random.default_rng(s) for s in root.spawn(5)[3:5])
    sim = SceneSimulator(profile, sc.infos, s_est)
    tracker = None
    est_period = 1.0 / cfg.estimator.rate_hz
    if variant == "tracker":
        from tracker.config import load_config

        tcfg = load_config(preset=cfg.tracker_preset, overrides=list(cfg.tracker_set))
        if cfg.tracker_process == "worker":
            from tracker.realtime import RealtimeTracker

            tracker = RealtimeTracker(tcfg, sc.infos)
        else:
            from tracker.tracker import Tracker

            tracker = Tracker(tcfg, sc.infos)
        tracker_radius = {int(k): float(v.bounding_sphere_radius) for k, v in sc.infos.items()}
        # one table per update, long enough for the next one (a missed one reloads the table)
        tref = TrackerReference(tracker.config, tracker_radius, dt, int(round(1.5 * est_period * rate)) + 1)
    inline: list[tuple] = []  # tracker_process inline: the updates to make when the worker's state is taken
    limiter = JumpLimiter(cfg.limiter) if variant == "per_frame_limited" else None
    blend = Blend(cfg.reference_blend_s)
    limits = cfg.panda.limits
    tau_max = np.asarray(limits.torque, float)
    qd_max = np.asarray(limits.joint_velocity, float)
    tau_prev: np.ndarray | None = None
    sync_at: float | None = None  # when the tracker's state of the newest update is taken (see TRACKER_UPDATE_S)
    max_extra = cfg.tracker_max_extrapolation_s
    held: tuple | None = None  # ((track id, its last measurement time), the pose held from where it crossed)
    ref_s = 0.0  # wall time of the tracker reference per tick (the followed track's prediction)
    waits: list[float] = []  # wall time the loop waited for the tracker's worker at each update

    buf = PoseBuffer(int(rate * (cfg.estimator.latency + 2.0 / cfg.estimator.rate_hz + 1.0)))
    T_cf_meas = invert(sc.T_fc_measured)
    cam_steps = set(int(round(k * rate / cam.fps)) for k in range(int(cfg.duration * cam.fps) + 1))
    ext_every = max(1, int(round(cam.fps / cam.external_fps)))
    next_est = 0.0
    pending: list[dict] = []
    rec = Record(variant)
    keys = {"t": (), "q": (7,), "qd": (7,), "tau": (7,), "tau_cmd": (7,), "T_wf": (4, 4), "twist": (6,),
            "T_wo_ref": (4, 4), "ref_valid": (), "ref_reason": (), "T_wo_gt": (4, 4), "T_wc": (4, 4), "cover": (),
            "err_t": (), "err_r": (), "track_sigma_t": (), "track_id": (), "held": (), "rate_limited": (7,),
            "torque_limited": (7,), "velocity_over": (7,)}
    ticks = {k: np.full((n,) + s, np.nan) for k, s in keys.items()}
    frames_t, frames_vis = [], []
    path_T, path_tw = sc.path.at(np.arange(n) * dt)
    T_des_cf = sc.T_oc_des @ T_cf_meas
    T_wo_ref = path_T[0].copy()  # until a reference arrives the robot holds its start pose
    T_target = T_wo_ref  # per_frame_limited: the limiter's target, reached through the blend
    ref_valid = variant == "ground_truth"
    # why there is no valid reference: 1 none yet, 2 the newest estimate has no target (occluded, missed),
    # 3 the target was estimated but the variant did not take it (limiter, track not confident)
    reason = 0 if ref_valid else 1
    seen_target = False  # the newest estimate had the target
    initialised = False
    held_valid = False
    have_track = False
    followed: int | None = None
    est_newest: np.ndarray | None = None  # the newest target estimate in the world (for the overlay)
    ext_rgb = np.zeros((cam.height, cam.width, 3), np.uint8)
    sat_ticks = 0
    margin = math.radians(cfg.panda.joint_limit_margin_deg)
    sat_limit = max(1, int(round(cfg.panda.torque_saturation_s * rate)))
    frame_k = 0
    wall0 = time.perf_counter()
    k = 0
    try:
        for k in range(n):
            t = k * dt
            q, qd = data.qpos.copy(), data.qvel.copy()
            q_meas = q + s_enc.normal(0.0, cfg.panda.joint_noise, 7) if cfg.panda.joint_noise > 0 else q
            buf.push(t, ctrl.flange_pose(q_meas) @ sc.T_fc_measured)
            # estimates whose latency has passed: the reference (a), the limiter, the tracker (b)
            while pending and pending[0]["t_arrival"] <= t + 1e-9:
                e = pending.pop(0)
                stamp, T_wc_img = buf.at(e["t_image"])
                e["t_pose"], e["T_wc_measured"] = stamp, T_wc_img
                dets = e["detections"]
                tgt = [d for d in dets if d.obj_id == sc.target_id]
                seen_target = bool(tgt)
                if tgt:
                    d = max(tgt, key=lambda d: d.score)
                    est_newest = T_wc_img @ d.T_co
                    if variant == "per_frame":
                        T_wo_ref = est_newest
                        initialised = True
                    elif limiter is not None:
                        accepted = limiter.offer(t, est_newest)
                        if accepted:
                            T_target = limiter.target
                            blend.start(t, T_wo_ref, T_target)  # from the start pose too: no step
                            initialised = True
                        held_valid = accepted
                if variant == "per_frame":
                    held_valid = seen_target
                elif limiter is not None and not tgt:
                    held_valid = False
                if tracker is not None:
                    update = (e["t_image"], T_wc_img, [Detection(d.obj_id, d.T_co, d.n_px, d.score) for d in dets])
                    if cfg.tracker_process == "worker":
                        tracker.update(*update)
                    else:
                        inline.append(update)
                    sync_at = t + TRACKER_UPDATE_S
                e["t_ref"] = sync_at if tracker is not None else t  # when it reaches the reference
                rec.estimates.append(e)
            if variant == "ground_truth":
                T_wo_ref = path_T[k]
            elif variant == "per_frame":
                ref_valid = held_valid
            elif limiter is not None:
                ref_valid = held_valid
                T_wo_ref = blend.apply(t, T_target)
            elif tracker is not None:
                w0 = time.perf_counter()
                synced = False
                if sync_at is not None and t >= sync_at - 1e-9:
                    # the worker had TRACKER_UPDATE_S of simulated time (physics ran meanwhile): take its state;
                    # a sync round trip only when it is not done (each costs a wake-up of both processes)
                    w1 = time.perf_counter()
                    if inline:  # the same updates, made here: the same state as the worker's
                        for update in inline:
                            tracker.update(*update)
                        inline.clear()
                    elif cfg.tracker_process == "worker" and tracker.pending:  # the update is still running
                        tracker.sync()
                    waits.append(time.perf_counter() - w1)
                    # the target label's tracks only: suppression is per label, so their prediction is the same
                    # as from all tracks; predicted once for every tick up to the next update
                    snap = tracker.snapshot()
                    tref.load(snap.subset(snap.obj_id == sc.target_id), t)
                    sync_at = None
                    synced = True
                best = tref.at(t, followed)
                ref_valid = best is not None and best.valid
                have_track = best is not None
                if best is not None:
                    if best.track_id != followed:
                        synced = True  # a switch of track is blended like an update
                    followed = best.track_id
                    T_new = best.T_wo
                    key = (best.track_id, best.t_last)
                    if held is not None and held[0] == key:
                        T_new = held[1]
                    elif best.sigma_t > cfg.tracker_hold_sigma_t or t - best.t_last > max_extra:
                        # the motion model is no longer to be trusted: hold where it stopped being
                        held = (key, T_new)
                    if synced:
                        blend.start(t, T_wo_ref, T_new)
                    T_wo_ref = blend.apply(t, T_new)
                    initialised = True
                    ticks["held"][k] = float(held is not None and held[0] == key)
                    ticks["track_sigma_t"][k] = best.sigma_t
                    ticks["track_id"][k] = best.track_id
                ref_s += time.perf_counter() - w0
            if variant != "ground_truth":
                reason = 0 if ref_valid else (1 if not initialised else (3 if seen_target else 2))
            out = ctrl.step(q, qd, T_wo_ref @ T_des_cf)
            # the command path of a real Panda: libfranka's rate limiter, then the torque limits
            tau_rl, at_rate = limit_rate(out.tau, tau_prev, limits.torque_rate, dt) if limits.rate_limit else \
                (out.tau, np.zeros(7, bool))
            at_torque = np.abs(tau_rl) > tau_max
            tau = np.clip(tau_rl, -tau_max, tau_max)
            tau_prev = tau
            T_wc = out.T_wf @ sc.T_fc
            cover = cover_at(occ.phases, t)
            if k in cam_steps:
                T_wo = [path_T[k]] + sc.T_wo_static
                sheet = sheet_pose(occ, cover, path_T[k][:3, 3], T_wc, sc.radius)
                visual.set_joints(built.data, q)
                built.set_poses(T_wc, T_wo, [sheet])
                is_est = t >= next_est - 1e-9
                if is_est:
                    next_est += est_period
                    rgbd = hand_r.render_rgbd(built.data)
                    rgb = rgbd[0]
                    # image speed of the object centres, for the blur input
                    speeds = []
                    for i in range(len(sc.obj_ids)):
                        p1 = invert(T_wc) @ np.append(T_wo[i][:3, 3], 1.0)
                        v_w = (T_wo[i][:3, :3] @ path_tw[k, 3:]) if i == 0 else np.zeros(3)
                        v_c = invert(T_wc)[:3, :3] @ (v_w - out.twist[:3] - np.cross(out.twist[3:], T_wo[i][:3, 3]
                                                                                     - T_wc[:3, 3]))
                        f = sc.K[0, 0]
                        z = max(p1[2], 1e-3)
                        speeds.append(f * math.hypot(v_c[0] / z - p1[0] * v_c[2] / z**2,
                                                     v_c[1] / z - p1[1] * v_c[2] / z**2))
                    fr = _frame_input(sc, hand_r, built, T_wc, T_wo, rgbd, frame_k, np.array(speeds))
                    sims = sim.frame(fr)
                    pending.append({"t_image": t, "t_arrival": t + cfg.estimator.latency, "frame": frame_k,
                                    "detections": sims, "target_visib": float(fr.visib[0])})
                    frames_vis.append(float(fr.visib[0]))
                else:
                    rgb = hand_r.render_rgb(built.data)
                    frames_vis.append(float("nan"))
                frames_t.append(t)
                if on_frame is not None:
                    if frame_k % ext_every == 0:
                        ext_rgb = ext_r.render_rgb(built.data)
                    T_wc_now = buf.at(t)[1]
                    info = {"t": t, "cover": cover, "T_wc_measured": T_wc_now, "T_wc": T_wc,
                            "estimate": est_newest, "tracker": T_wo_ref if (variant == "tracker" and have_track)
                            or (variant == "per_frame_limited" and initialised) else None, "phase": phase_of(cover)}
                    on_frame(frame_k, rgb, ext_rgb, info)
                frame_k += 1
            T_oc = invert(path_T[k]) @ T_wc
            E = invert(sc.T_oc_des) @ T_oc
            row = {"t": t, "q": q, "qd": qd, "tau": tau, "tau_cmd": out.tau, "T_wf": out.T_wf, "twist": out.twist,
                   "T_wo_ref": T_wo_ref, "ref_valid": float(ref_valid), "ref_reason": reason,
                   "T_wo_gt": path_T[k], "T_wc": T_wc, "rate_limited": at_rate, "torque_limited": at_torque,
                   "velocity_over": np.abs(qd) > qd_max,
                   "cover": cover, "err_t": float(np.linalg.norm(E[:3, 3])),
                   "err_r": float(np.arccos(np.clip((np.trace(E[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))}
            for key, v in row.items():
                ticks[key][k] = v
            # an unstable loop: stop cleanly, keep what was recorded
            sat_ticks = sat_ticks + 1 if np.any(at_torque) else 0
            if sat_ticks >= sat_limit:
                rec.stopped = (f"torque limit: the commanded torque stayed saturated for {sat_ticks / rate:.3f} s "
                               f"at t = {t:.3f} s (unstable loop? check controller gains)")
                break
            near = (q < arm.lower + margin) | (q > arm.upper - margin)
            if np.any(near):
                j = int(np.flatnonzero(near)[0])
                rec.stopped = (f"joint limit: panda_joint{j + 1} at {q[j]:.3f} rad reached its limit "
                               f"[{arm.lower[j]:.3f}, {arm.upper[j]:.3f}] at t = {t:.3f} s (unstable loop? "
                               "check controller gains)")
                break
            if not np.all(np.isfinite(q)):
                rec.stopped = f"the simulation diverged at t = {t:.3f} s"
                break
            data.qfrc_applied[:] = tau
            mujoco.mj_step(phys, data)
            if progress is not None and k % 100 == 0:
                progress(k, n)
        else:
            k = n
        if progress is not None:
            progress(n, n)
    finally:
        hand_r.close()
        ext_r.close()
        if tracker is not None:
            if cfg.tracker_process == "worker":
                tracker.sync()  # the worker's counters (the loop only syncs when an update is late)
            rec.tracker = {"stats": dict(tracker.stats), "reference_s": ref_s - sum(waits), "sync_waits_s": waits}
            if cfg.tracker_process == "worker":
                tracker.close()
    m = k + 1 if rec.stopped else n
    rec.ticks = {key: v[:m] for key, v in ticks.items()}
    rec.frames = {"t": np.array(frames_t), "target_visib": np.array(frames_vis)}
    rec.wall_s = time.perf_counter() - wall0
    rec.sim_s = m * dt
    return rec
