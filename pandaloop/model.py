"""The simulated Panda, built in code from the URDF and collision meshes that ``example-robot-data`` ships.

pinocchio reads the URDF (``synth.motion.robot.load_panda``); the two finger joints are locked closed
(``buildReducedModel``, their links' inertia merged into link 7), which leaves the 7-joint arm the controller and
the physics share. The MuJoCo physics model is generated from that reduced model, body by body: the joint
placements, the z-axis hinges, the masses, centres of mass and inertia tensors and the joint limits are pinocchio's
(so both agree on kinematics and dynamics to round-off), plus the reflected motor inertia (``armature``) and
viscous friction the URDF lacks. It has no geometry (contacts are off: the loop never touches anything). The
render model (``poserender.scene.BuiltScene``) gets the links as mocap bodies with the collision STL meshes (MuJoCo
cannot read the visual DAE meshes), posed from the physics state at each rendered frame, and a fixed external
camera.

Frames: world (``synth``: table top z = 0), base ``T_wb`` (``panda_link0``), flange ``panda_hand``, OpenCV camera
``T_fc`` (``synth.motion.robot.hand_eye_transform``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from poserender.backend import mujoco
from poserender.camera import configure_camera, mj_camera_pose, rotation_to_quat_wxyz
from poserender.renderer import GROUP_SCENERY
from synth.api import FLANGE_FRAME, N_ARM, load_panda

LINK_RGBA = (0.93, 0.93, 0.93, 1.0)
HAND_RGBA = (0.25, 0.25, 0.28, 1.0)


@dataclass(frozen=True)
class PandaArm:
    """The 7-joint arm: pinocchio ``model`` (fingers locked), its collision ``geometry`` model, the flange frame
    id, joint limits (rad) and effort limits (N m)."""

    model: object
    geometry: object
    flange_id: int
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray


@functools.lru_cache(maxsize=1)
def panda_arm() -> PandaArm:
    """The arm from ``example-robot-data``'s Panda (offline), built once per process."""
    import example_robot_data
    import pinocchio as pin

    full, _ = load_panda()
    geom = example_robot_data.load("panda").collision_model
    lock = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
    model, geometry = pin.buildReducedModel(full, geom, lock, pin.neutral(full))
    if model.nq != N_ARM:
        raise RuntimeError(f"reduced Panda has {model.nq} joints, expected {N_ARM}")
    return PandaArm(model, geometry, model.getFrameId(FLANGE_FRAME), model.lowerPositionLimit.copy(),
                    model.upperPositionLimit.copy(), model.effortLimit.copy())


def _body_quat(R: np.ndarray) -> list[float]:
    return rotation_to_quat_wxyz(R).tolist()


def build_physics(T_wb: np.ndarray, rate_hz: float, armature: float, damping: float) -> mujoco.MjModel:
    """MuJoCo model of the arm on a fixed base at ``T_wb``, time step ``1 / rate_hz``, no contacts. Joints are
    actuated through ``qfrc_applied`` (torque control); MuJoCo adds gravity, so the controller compensates it."""
    arm = panda_arm()
    m = arm.model
    s = mujoco.MjSpec()
    s.modelname = "panda_physics"
    s.option.timestep = 1.0 / float(rate_hz)
    s.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    s.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    s.compiler.degree = False  # joint ranges in radians
    s.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    base = s.worldbody.add_body(name="panda_link0", pos=T_wb[:3, 3].tolist(), quat=_body_quat(T_wb[:3, :3]))
    parents = {0: base}
    for j in range(1, m.njoints):
        M = m.jointPlacements[j]
        body = parents[m.parents[j]].add_body(name=f"link{j}", pos=M.translation.tolist(),
                                              quat=_body_quat(M.rotation))
        inertia = m.inertias[j]
        I = inertia.inertia
        body.mass = float(inertia.mass)
        body.ipos = inertia.lever.tolist()
        body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
        body.explicitinertial = True
        body.add_joint(name=m.names[j], type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                       range=[float(arm.lower[j - 1]), float(arm.upper[j - 1])],
                       limited=mujoco.mjtLimited.mjLIMITED_TRUE, armature=float(armature),
                       damping=float(damping))
        parents[j] = body
    return s.compile()


def _geometry_parts(arm: PandaArm) -> list[tuple[int, str, object, np.ndarray]]:
    """``(joint, name, mesh file or box half sizes, T_joint_geom)`` of each collision part."""
    out = []
    for g in arm.geometry.geometryObjects:
        T = g.placement.homogeneous.copy()
        path = Path(g.meshPath) if g.meshPath else None
        if path is not None and path.suffix.lower() == ".stl" and path.is_file():
            out.append((int(g.parentJoint), g.name, path, T))
        elif hasattr(g.geometry, "halfSide"):
            out.append((int(g.parentJoint), g.name, np.asarray(g.geometry.halfSide, float), T))
    return out


class RobotVisual:
    """Adds the arm (mocap link bodies with the collision meshes) and an external camera to a render spec
    (``SceneSpec.decorate``), and poses the links from joint angles."""

    def __init__(self, T_wb: np.ndarray, ext_T_wc: np.ndarray, ext_K: np.ndarray, ext_size: tuple[int, int]):
        self.arm = panda_arm()
        self.T_wb = np.asarray(T_wb, float)
        self.ext_T_wc, self.ext_K, self.ext_size = ext_T_wc, ext_K, ext_size
        self.parts = _geometry_parts(self.arm)
        self.joints = sorted({j for j, *_ in self.parts})
        self._mocap: dict[int, int] = {}
        import pinocchio as pin

        self._pin = pin
        self._data = self.arm.model.createData()

    def decorate(self, s: mujoco.MjSpec) -> None:
        meshes: dict[Path, str] = {}
        bodies = {j: s.worldbody.add_body(name=f"robot_link{j}", mocap=True, pos=[0, 0, -50]) for j in self.joints}
        for k, (j, name, shape, T) in enumerate(self.parts):
            rgba = HAND_RGBA if ("finger" in name or "hand" in name) else LINK_RGBA
            kw = dict(name=f"robot_geom{k}", pos=T[:3, 3].tolist(), quat=_body_quat(T[:3, :3]), rgba=list(rgba),
                      group=GROUP_SCENERY, contype=0, conaffinity=0)
            if isinstance(shape, Path):
                if shape not in meshes:
                    meshes[shape] = f"robot_mesh{len(meshes)}"
                    s.add_mesh(name=meshes[shape], file=str(shape))
                bodies[j].add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=meshes[shape], **kw)
            else:
                bodies[j].add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=shape.tolist(), **kw)
        pos, xmat = mj_camera_pose(self.ext_T_wc)
        cam = s.worldbody.add_camera(name="external", pos=pos.tolist(), quat=_body_quat(xmat))
        configure_camera(cam, self.ext_K, *self.ext_size)

    def bind(self, model: mujoco.MjModel) -> None:
        """Look up the link bodies in the compiled render model."""
        for j in self.joints:
            self._mocap[j] = int(model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                                     f"robot_link{j}")])

    def set_joints(self, data: mujoco.MjData, q: np.ndarray) -> None:
        """Pose the links for joint angles ``q`` (7,) (mocap only: call the scene's ``set_poses`` after)."""
        self._pin.forwardKinematics(self.arm.model, self._data, np.asarray(q, float))
        for j, mid in self._mocap.items():
            T = self.T_wb @ self._data.oMi[j].homogeneous
            data.mocap_pos[mid] = T[:3, 3]
            data.mocap_quat[mid] = rotation_to_quat_wxyz(T[:3, :3])
