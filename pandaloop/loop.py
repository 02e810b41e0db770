"""The closed loop: Panda physics at 1 kHz, the hand camera, the per-frame estimator with its rate and latency,
and the impedance controller whose object reference comes from one of the strategies of
:mod:`pandaloop.strategies` (per-frame, per-frame jump-limited, tracker, ground truth).

:func:`build_scenario` draws everything a seed fixes (object path, distractors, hand-eye error) and checks the
config against the world (label, reach, view); :func:`run_variant` runs one closed loop and returns its record.
Each tick: encoders -> measured camera pose into the buffer; arrived estimates -> the reference strategy; its
reference -> control -> torque, through libfranka's rate limiter and torque limits (``panda.limits``); a camera
frame when due (render, and every ``1 / estimator.rate_hz`` the estimator's input); step.
Each random draw comes from its own named stream of the seed (:func:`random_streams`), so the variants see the
same draws wherever they see the same images.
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
from pandaloop.reference import limit_rate, select_index
from pandaloop.strategies import STRATEGIES
from posebop.layout import DEFAULT_FPS
from posecore.errors import ConfigError, UserError
from posecore.geometry import invert, se3_exp
from poserender.placement import PlacementError, free_spot
from synth.api import (
    ObjectPath,
    RobotConfig,
    base_pose,
    dmp_object_path,
    hand_eye_transform,
    look_at,
    nominal_configuration,
)

Progress = Callable[[int, int], None]
BLUR_PX = 2.0  # the target's image motion during the exposure above which the frame counts as blurred
PROFILE_FPS = DEFAULT_FPS  # the estimator profiles' per-frame correlations were calibrated on the datasets' frames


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
    rng = random_streams(cfg.seed)
    s_path, s_place, s_hand = rng["path"], rng["placement"], rng["hand_eye"]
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
            raise ConfigError(f"{source}: distractors: no free place on the table for {hope.name} ({exc}): fewer "
                              "distractors, or a larger target.workspace") from None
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
    cpu_s: float = 0.0  # CPU time of the loop's process: unlike wall time, not inflated by other work on the machine
    sim_s: float = 0.0


def _frame_input(sc: Scenario, renderer, built, T_wc: np.ndarray, T_wo: list[np.ndarray], rgb_depth, im_id: int,
                 twists_px: np.ndarray):
    """The estimator's input for one rendered image (``synth.measure.simulator.FrameInput``)."""
    from synth.api import FrameInput, instance_ground_truth, ray_norms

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
    from synth.api import load_profile

    base = load_profile(cfg.estimator.profile)
    rho = base.detection.correlation ** (PROFILE_FPS / cfg.estimator.rate_hz)
    return load_profile(cfg.estimator.profile, [f"detection.correlation={rho:.6g}"])


def select_track(tracks, obj_id: int, followed: int | None, t: float = 0.0, stale_s: float = math.inf):
    """The reference track of label ``obj_id`` among ``tracks`` (``TrackState``s) by
    :func:`pandaloop.reference.select_index`'s rule; None when the label has none."""
    label = [tr for tr in tracks if tr.obj_id == obj_id]
    ids = [tr.track_id for tr in label]
    i = select_index([tr.valid for tr in label], [tr.score for tr in label], [tr.n_meas for tr in label],
                     [tr.t_last for tr in label], ids.index(followed) if followed in ids else None, t, stale_s)
    return None if i is None else label[i]


RECORD_FIELDS = {"t": (), "q": (7,), "qd": (7,), "tau": (7,), "tau_cmd": (7,), "T_wf": (4, 4), "twist": (6,),
                 "T_wo_ref": (4, 4), "ref_valid": (), "ref_reason": (), "T_wo_gt": (4, 4), "T_wc": (4, 4),
                 "cover": (), "err_t": (), "err_r": (), "track_sigma_t": (), "track_id": (), "held": (),
                 "rate_limited": (7,), "torque_limited": (7,), "velocity_over": (7,)}  # per tick: shape


def random_streams(seed: int) -> dict[str, np.random.Generator]:
    """The seed's independent random streams, by name (the order of the names fixes which stream is which)."""
    names = ("path", "placement", "hand_eye", "encoders", "estimator")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {name: np.random.default_rng(s) for name, s in zip(names, children, strict=True)}


class _Loop:
    """One closed-loop run's world (physics, controller, scene, renderers, estimator) and its state."""

    def __init__(self, sc: Scenario, variant: str, on_frame) -> None:
        from pandaloop.controller import ImpedanceController
        from poserender.backend import mujoco
        from poserender.renderer import OffscreenRenderer
        from poserender.scene import BoxSpec, BuiltScene, SceneSpec
        from synth.api import SceneSimulator

        self.sc, self.cfg, self.on_frame, self.mj = sc, sc.cfg, on_frame, mujoco
        cfg, cam, occ = sc.cfg, sc.cfg.camera, sc.cfg.occluder
        self.rate = cfg.controller.rate_hz
        self.dt = 1.0 / self.rate
        self.n = int(round(cfg.duration * self.rate))
        self.arm = panda_arm()
        self.phys = build_physics(sc.T_wb, self.rate, cfg.panda.armature, cfg.panda.joint_damping)
        self.data = mujoco.MjData(self.phys)
        self.data.qpos[:] = sc.q0
        mujoco.mj_forward(self.phys, self.data)
        self.ctrl = ImpedanceController(self.arm, cfg.controller, sc.T_wb, sc.q0, cfg.panda.armature)
        self.visual = RobotVisual(sc.T_wb, sc.ext_T_wc, intrinsics(cam.width, cam.height, 50.0).K,
                                  (cam.width, cam.height))
        sheet = BoxSpec((occ.size[0] / 2, occ.size[1] / 2, 0.001), tuple(occ.rgba))
        self.built = BuiltScene(SceneSpec(objects=[sc.models[i] for i in sc.obj_ids], K=sc.K, width=cam.width,
                                          height=cam.height, boxes=[sheet], background=((0.75, 0.8, 0.88),
                                          (0.35, 0.38, 0.45)), decorate=self.visual.decorate))
        self.visual.bind(self.built.model)
        self.hand_r = OffscreenRenderer(self.built.model, cam.width, cam.height)
        self.ext_r = OffscreenRenderer(self.built.model, cam.width, cam.height, main_cam="external",
                                       crop_cam="external")
        rng = random_streams(cfg.seed)
        self.s_enc = rng["encoders"]
        self.sim = SceneSimulator(estimator_profile(cfg), sc.infos, rng["estimator"])
        self.est_period = 1.0 / cfg.estimator.rate_hz
        self.path_T, self.path_tw = sc.path.at(np.arange(self.n) * self.dt)
        self.ref = STRATEGIES[variant](sc, self.path_T[0].copy(), self.dt)
        self.buf = PoseBuffer(int(self.rate * (cfg.estimator.latency + 2.0 / cfg.estimator.rate_hz + 1.0)))
        self.T_des_cf = sc.T_oc_des @ invert(sc.T_fc_measured)
        self.cam_steps = set(int(round(k * self.rate / cam.fps)) for k in range(int(cfg.duration * cam.fps) + 1))
        self.ext_every = max(1, int(round(cam.fps / cam.external_fps)))
        self.next_est = 0.0
        self.pending: list[dict] = []
        self.rec = Record(variant)
        self.ticks = {k: np.full((self.n,) + s, np.nan) for k, s in RECORD_FIELDS.items()}
        self.frames_t: list[float] = []
        self.frames_vis: list[float] = []
        self.seen_target = False  # the newest estimate had the target
        self.est_newest: np.ndarray | None = None  # the newest target estimate in the world (for the overlay)
        self.ext_rgb = np.zeros((cam.height, cam.width, 3), np.uint8)
        limits = cfg.panda.limits
        self.tau_max = np.asarray(limits.torque, float)
        self.qd_max = np.asarray(limits.joint_velocity, float)
        self.sat_limit = max(1, int(round(cfg.panda.torque_saturation_s * self.rate)))
        self.margin = math.radians(cfg.panda.joint_limit_margin_deg)
        self.tau_prev: np.ndarray | None = None
        self.sat_ticks = 0
        self.frame_k = 0

    def deliver(self, t: float) -> None:
        """The estimates whose latency has passed, to the reference strategy (with the image's camera pose)."""
        while self.pending and self.pending[0]["t_arrival"] <= t + 1e-9:
            e = self.pending.pop(0)
            stamp, T_wc_img = self.buf.at(e["t_image"])
            e["t_pose"], e["T_wc_measured"] = stamp, T_wc_img
            dets = e["detections"]
            tgt = [d for d in dets if d.obj_id == self.sc.target_id]
            self.seen_target = bool(tgt)
            target = None
            if tgt:
                target = T_wc_img @ max(tgt, key=lambda d: d.score).T_co
                self.est_newest = target
            e["t_ref"] = self.ref.estimate(t, T_wc_img, dets, target, e["t_image"])  # when it reaches the reference
            self.rec.estimates.append(e)

    def reason(self) -> int:
        """Why there is no valid reference: 0 there is one, 1 none yet, 2 the newest estimate has no target
        (occluded, missed), 3 the target was estimated but the strategy did not take it (limiter, track not
        confident)."""
        r = self.ref
        return 0 if r.valid else (1 if not r.initialised else (3 if self.seen_target else 2))

    def command(self, q: np.ndarray, qd: np.ndarray):
        """The controller's torque for the reference, through the command path of a real Panda: libfranka's
        rate limiter, then the torque limits."""
        limits = self.cfg.panda.limits
        out = self.ctrl.step(q, qd, self.ref.T_wo @ self.T_des_cf)
        tau_rl, at_rate = limit_rate(out.tau, self.tau_prev, limits.torque_rate, self.dt) if limits.rate_limit \
            else (out.tau, np.zeros(7, bool))
        at_torque = np.abs(tau_rl) > self.tau_max
        tau = np.clip(tau_rl, -self.tau_max, self.tau_max)
        self.tau_prev = tau
        return out, tau, at_rate, at_torque

    def _image_speeds(self, k: int, T_wc: np.ndarray, T_wo: list[np.ndarray], twist: np.ndarray) -> np.ndarray:
        """Image speed (px/s) of the object centres, for the blur input."""
        speeds = []
        T_cw = invert(T_wc)
        for i in range(len(self.sc.obj_ids)):
            p1 = T_cw @ np.append(T_wo[i][:3, 3], 1.0)
            v_w = (T_wo[i][:3, :3] @ self.path_tw[k, 3:]) if i == 0 else np.zeros(3)
            v_c = T_cw[:3, :3] @ (v_w - twist[:3] - np.cross(twist[3:], T_wo[i][:3, 3] - T_wc[:3, 3]))
            f = self.sc.K[0, 0]
            z = max(p1[2], 1e-3)
            speeds.append(f * math.hypot(v_c[0] / z - p1[0] * v_c[2] / z**2, v_c[1] / z - p1[1] * v_c[2] / z**2))
        return np.array(speeds)

    def camera(self, k: int, t: float, q: np.ndarray, out, cover: float) -> None:
        """A hand camera frame: rendered, and every ``1 / estimator.rate_hz`` the estimator's input."""
        sc, occ = self.sc, self.cfg.occluder
        T_wc = out.T_wf @ sc.T_fc
        T_wo = [self.path_T[k]] + sc.T_wo_static
        sheet = sheet_pose(occ, cover, self.path_T[k][:3, 3], T_wc, sc.radius)
        self.visual.set_joints(self.built.data, q)
        self.built.set_poses(T_wc, T_wo, [sheet])
        if t >= self.next_est - 1e-9:
            self.next_est += self.est_period
            rgbd = self.hand_r.render_rgbd(self.built.data)
            rgb = rgbd[0]
            fr = _frame_input(sc, self.hand_r, self.built, T_wc, T_wo, rgbd, self.frame_k,
                              self._image_speeds(k, T_wc, T_wo, out.twist))
            self.pending.append({"t_image": t, "t_arrival": t + self.cfg.estimator.latency, "frame": self.frame_k,
                                 "detections": self.sim.frame(fr), "target_visib": float(fr.visib[0])})
            self.frames_vis.append(float(fr.visib[0]))
        else:
            rgb = self.hand_r.render_rgb(self.built.data)
            self.frames_vis.append(float("nan"))
        self.frames_t.append(t)
        if self.on_frame is not None:
            if self.frame_k % self.ext_every == 0:
                self.ext_rgb = self.ext_r.render_rgb(self.built.data)
            info = {"t": t, "cover": cover, "T_wc_measured": self.buf.at(t)[1], "T_wc": T_wc,
                    "estimate": self.est_newest, "tracker": self.ref.overlay(), "phase": phase_of(cover)}
            self.on_frame(self.frame_k, rgb, self.ext_rgb, info)
        self.frame_k += 1

    def stop_reason(self, t: float, q: np.ndarray, at_torque: np.ndarray) -> str | None:
        """Why an unstable loop stops here (None: it goes on)."""
        arm, rate = self.arm, self.rate
        self.sat_ticks = self.sat_ticks + 1 if np.any(at_torque) else 0
        if self.sat_ticks >= self.sat_limit:
            return (f"torque limit: the commanded torque stayed saturated for {self.sat_ticks / rate:.3f} s at "
                    f"t = {t:.3f} s (unstable loop? check controller gains)")
        near = (q < arm.lower + self.margin) | (q > arm.upper - self.margin)
        if np.any(near):
            j = int(np.flatnonzero(near)[0])
            return (f"joint limit: panda_joint{j + 1} at {q[j]:.3f} rad reached its limit [{arm.lower[j]:.3f}, "
                    f"{arm.upper[j]:.3f}] at t = {t:.3f} s (unstable loop? check controller gains)")
        if not np.all(np.isfinite(q)):
            return f"the simulation diverged at t = {t:.3f} s"
        return None

    def step(self, k: int) -> bool:
        """One 1 kHz tick; False when the loop stopped."""
        sc, cfg = self.sc, self.cfg
        t = k * self.dt
        q, qd = self.data.qpos.copy(), self.data.qvel.copy()
        q_meas = q + self.s_enc.normal(0.0, cfg.panda.joint_noise, 7) if cfg.panda.joint_noise > 0 else q
        self.buf.push(t, self.ctrl.flange_pose(q_meas) @ sc.T_fc_measured)
        self.deliver(t)
        row: dict = {}
        self.ref.tick(t, self.path_T[k], row)
        out, tau, at_rate, at_torque = self.command(q, qd)
        T_wc = out.T_wf @ sc.T_fc
        cover = cover_at(cfg.occluder.phases, t)
        if k in self.cam_steps:
            self.camera(k, t, q, out, cover)
        E = invert(sc.T_oc_des) @ (invert(self.path_T[k]) @ T_wc)
        row.update({"t": t, "q": q, "qd": qd, "tau": tau, "tau_cmd": out.tau, "T_wf": out.T_wf,
                    "twist": out.twist, "T_wo_ref": self.ref.T_wo, "ref_valid": float(self.ref.valid),
                    "ref_reason": self.reason(), "T_wo_gt": self.path_T[k], "T_wc": T_wc, "rate_limited": at_rate,
                    "torque_limited": at_torque, "velocity_over": np.abs(qd) > self.qd_max,
                    "cover": cover, "err_t": float(np.linalg.norm(E[:3, 3])),
                    "err_r": float(np.arccos(np.clip((np.trace(E[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)))})
        for key, v in row.items():
            self.ticks[key][k] = v
        self.rec.stopped = self.stop_reason(t, q, at_torque)
        if self.rec.stopped:
            return False
        self.data.qfrc_applied[:] = tau
        self.mj.mj_step(self.phys, self.data)
        return True

    def close(self) -> None:
        self.hand_r.close()
        self.ext_r.close()
        self.rec.tracker = self.ref.close()


def run_variant(sc: Scenario, variant: str, on_frame: Callable[[int, np.ndarray, np.ndarray, dict], None]
                | None = None, progress: Progress | None = None) -> Record:
    """One closed-loop run with the reference from ``variant`` (:data:`pandaloop.strategies.STRATEGIES`).
    ``on_frame(k, hand_rgb, external_rgb, info)`` is called for every camera frame (the video writer). A loop
    that goes unstable stops: the record so far is returned with ``stopped`` set."""
    loop = _Loop(sc, variant, on_frame)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    k = 0
    try:
        for k in range(loop.n):
            if not loop.step(k):
                break
            if progress is not None and k % 100 == 0:
                progress(k, loop.n)
        else:
            k = loop.n
        if progress is not None:
            progress(loop.n, loop.n)
    finally:
        loop.close()
    rec = loop.rec
    m = k + 1 if rec.stopped else loop.n
    rec.ticks = {key: v[:m] for key, v in loop.ticks.items()}
    rec.frames = {"t": np.array(loop.frames_t), "target_visib": np.array(loop.frames_vis)}
    rec.wall_s = time.perf_counter() - wall0
    rec.cpu_s = time.process_time() - cpu0
    rec.sim_s = m * loop.dt
    return rec
