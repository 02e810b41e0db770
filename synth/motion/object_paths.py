"""Object trajectories for the dynamic dataset: random SE(3) waypoints in a workspace box joined by Cartesian DMP
segments (``synth.motion.dmp``), continuous in pose, velocity and (with ``blend`` > 0) acceleration at the waypoints.

Construction (all draws from the ``rng`` passed in, in a fixed order, so a seed gives the same path):

1. Waypoints every ``segment_s`` seconds: positions uniform in the workspace box (world frame, metres), orientations
   uniform on SO(3) (or, with ``max_waypoint_rotation_deg`` < 180, each a random turn of at most that from the
   previous one), world-frame linear / angular velocities with uniform random directions and magnitudes uniform in
   ``[0, max_speed]`` / ``[0, max_angular_speed]``.
2. Segment k is a DMP from waypoint k (pose and velocity) to waypoint k+1 (pose and velocity): segment k's goal
   velocity is segment k+1's start velocity, and the DMP honours both exactly (terminal correction, see
   ``dmp.py``), so the path is C1 in pose (position, orientation) at every waypoint. With ``blend`` > 0, segment
   k+1 also starts with the linear and angular acceleration segment k ended with (``a0`` / ``omega_dot0`` of
   ``CartesianDMP.rollout``, blended into its own forcing over that fraction of the segment), so the path is C2:
   the plain DMP's start acceleration would be a step there (at 30 fps the frame-to-frame velocity change at the
   waypoint frames is 12-30x its mid-segment median with the paper's weights; with ``blend`` 0.2 at most ~2x,
   ``benchmarks/bench_dmp_paths.py``). The first segment is a plain DMP. Segment k+1 starts from segment k's
   actual end quaternion, so quaternion signs never flip.
3. Weights are uniform in ``+-weight_scale`` (the paper's 500) times ``position_scale`` (m) for position and
   ``rotation_scale`` (rad) for orientation. The authors generated DMPs in unit space and then *scaled the
   trajectories by 0.25 and lifted them by 0.55 m*; scaling a DMP trajectory by ``s`` is the same as scaling its
   start, goal, velocities and weights by ``s``, so ``position_scale = 0.25`` with waypoints drawn directly in a
   world box reproduces their motion (their lift is the box centre's height: the caller places the box); they did
   not scale rotations (``rotation_scale`` 1). In their setting (200/30 s segments, box [-0.25, 0.25]^2 x
   [0.3, 0.8] m, waypoint speeds up to 0.03 m/s and 0.1 rad/s) 30 fps speeds are 0.061 / 0.127 / 0.221 m/s and
   0.27 / 0.79 / 1.44 rad/s (median / RMS / p90, 20 paths of 351 frames) with ``blend`` 0, 0.053 / 0.115 / 0.201
   and 0.27 / 0.73 / 1.30 with ``blend`` 0.2; their generator: 0.063 / 0.149 / 0.250 and 0.27 / 0.79 / 1.42.
4. A segment whose positions leave the box by more than ``margin`` is redrawn (new weights; after half of
   ``MAX_TRIES`` the weights are also shrunk by 0.7 per try; the last try has zero weights), so objects stay in the
   box up to ``margin`` (the straight moving-target motion with zero weights stays within a few cm of the box).
   Large waypoint speeds on long segments (``tau v``) push most draws out of the box: keep them small there.

Collisions between objects (and with the table) are ignored, as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from posecore.geometry import (
    matrix_to_quat_wxyz,
    pose_from_pq_wxyz,
    quat_conj_wxyz,
    quat_from_rotvec_wxyz,
    quat_make_continuous,
    quat_mul_wxyz,
    quat_normalize,
    quat_shortest,
    quat_to_matrix_wxyz,
    quat_to_rotvec_wxyz,
    random_quat_wxyz,
)
from synth.config import DmpConfig
from synth.motion.dmp import CartesianDMP, DmpRollout

MAX_TRIES = 20  # draws of a segment's weights before it gives up (the last one with zero weights)
DMP_DT = 1e-3  # s, the DMP integration step
DEFAULT_DMP = DmpConfig()  # a frozen config: safe as a shared default argument


@dataclass(frozen=True)
class ObjectPath:
    """A DMP object path over ``[t_start, t_start + len(segments) * segment_s]`` (s). ``waypoints`` (k+1, 4, 4)
    ``T_wo`` at ``waypoint_times`` (k+1,); ``segments`` hold each DMP segment densely sampled (1 ms)."""

    t_start: float
    segment_s: float
    segments: tuple[DmpRollout, ...]
    waypoint_times: np.ndarray
    waypoints: np.ndarray

    @property
    def t_end(self) -> float:
        return self.t_start + len(self.segments) * self.segment_s

    def at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(T_wo (n, 4, 4), twist_b (n, 6))`` at ``times`` (s; clipped to the path's span): object poses in the
        world and body-frame twists ``[omega_b; v_b]`` (rad/s, m/s; ``T(t + dt) ~= T(t) @ se3_exp(twist_b dt)``).
        Interpolates the dense (1 ms) segment samples linearly (quaternions: normalised linear)."""
        times = np.atleast_1d(np.asarray(times, float))
        local = np.clip(times - self.t_start, 0.0, len(self.segments) * self.segment_s)
        k = np.minimum((local // self.segment_s).astype(int), len(self.segments) - 1)
        p = np.empty((len(times), 3))
        q = np.empty((len(times), 4))
        v = np.empty((len(times), 3))
        w = np.empty((len(times), 3))
        for j in np.unique(k):
            sel = k == j
            seg = self.segments[j]
            u = (local[sel] - j * self.segment_s) / (seg.t[1] - seg.t[0])
            i = np.clip(np.floor(u).astype(int), 0, len(seg.t) - 2)
            fr = (u - i)[:, None]
            p[sel] = seg.p[i] * (1 - fr) + seg.p[i + 1] * fr
            v[sel] = seg.v[i] * (1 - fr) + seg.v[i + 1] * fr
            w[sel] = seg.omega[i] * (1 - fr) + seg.omega[i + 1] * fr
            q[sel] = quat_normalize(seg.q[i] * (1 - fr) + seg.q[i + 1] * fr)
        R = quat_to_matrix_wxyz(q)
        twist = np.concatenate([np.einsum("nji,nj->ni", R, w), np.einsum("nji,nj->ni", R, v)], axis=1)
        return pose_from_pq_wxyz(p, q), twist


def _waypoint_orientations(rng: np.random.Generator, n: int, max_step_deg: float) -> np.ndarray:
    """``n`` waypoint quaternions: the first uniformly random; each next one uniformly random (180 deg) or a
    rotation of the previous one about a random axis by an angle uniform in [0, ``max_step_deg``]."""
    if max_step_deg >= 180.0:
        return np.stack([random_quat_wxyz(rng) for _ in range(n)])
    q = [random_quat_wxyz(rng)]
    for _ in range(n - 1):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = np.radians(rng.uniform(0.0, max_step_deg))
        q.append(quat_normalize(quat_mul_wxyz(q[-1], quat_from_rotvec_wxyz(axis * angle))))
    return np.stack(q)


def _random_vector(rng: np.random.Generator, max_norm: float) -> np.ndarray:
    d = rng.standard_normal(3)
    d /= max(np.linalg.norm(d), 1e-12)
    return d * rng.uniform(0.0, max_norm)


def _workspace(workspace) -> tuple[np.ndarray, np.ndarray]:
    ws = np.asarray(workspace, float)
    if ws.shape != (2, 3) or np.any(ws[1] < ws[0]):
        raise ValueError(f"workspace must be [[xmin, ymin, zmin], [xmax, ymax, zmax]] (m), got {ws.tolist()}")
    return ws[0], ws[1]


def dmp_object_path(rng: np.random.Generator, t_end: float, workspace, cfg: DmpConfig = DEFAULT_DMP,
                    t_start: float = 0.0) -> ObjectPath:
    """A random DMP path covering ``[t_start, t_end]`` (s) in the world-frame box ``workspace`` =
    ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` (m). See the module docstring."""
    lo, hi = _workspace(workspace)
    T = float(cfg.segment_s)
    n_seg = max(1, math.ceil((t_end - t_start) / T - 1e-9))
    dmp = CartesianDMP(cfg.n_basis, cfg.alpha, cfg.beta, dt=DMP_DT)
    wp_p = rng.uniform(lo, hi, (n_seg + 1, 3))
    wp_q = _waypoint_orientations(rng, n_seg + 1, cfg.max_waypoint_rotation_deg)
    wp_v = np.stack([_random_vector(rng, cfg.max_speed) for _ in range(n_seg + 1)])
    wp_w = np.stack([_random_vector(rng, cfg.max_angular_speed) for _ in range(n_seg + 1)])
    segs = []
    q_start = wp_q[0]
    a_start = omega_dot_start = None  # the first segment is a plain DMP
    for k in range(n_seg):
        for attempt in range(MAX_TRIES):
            W = dmp.sample_weights(rng, cfg.weight_scale * cfg.position_scale, cfg.weight_scale * cfg.rotation_scale)
            half = MAX_TRIES // 2
            shrink = 0.0 if attempt == MAX_TRIES - 1 else (1.0 if attempt < half else 0.7 ** (attempt - half + 1))
            if shrink != 1.0:
                W = type(W)(W.position * shrink, W.orientation * shrink)
            seg = dmp.rollout(wp_p[k], q_start, wp_p[k + 1], wp_q[k + 1], T, W, v0=wp_v[k], omega0=wp_w[k],
                              v_goal=wp_v[k + 1], omega_goal=wp_w[k + 1], a0=a_start, omega_dot0=omega_dot_start,
                              blend=cfg.blend or 1.0)  # (unused when blend is 0: no a0 is given)
            if np.all(seg.p >= lo - cfg.margin) and np.all(seg.p <= hi + cfg.margin):
                break
        segs.append(seg)
        q_start = seg.q[-1]
        if cfg.blend > 0:
            a_start, omega_dot_start = seg.a_end, seg.omega_dot_end
    wp_times = t_start + T * np.arange(n_seg + 1)
    qs = np.concatenate([[segs[0].q[0]], [s.q[-1] for s in segs]])
    return ObjectPath(float(t_start), T, tuple(segs), wp_times, pose_from_pq_wxyz(wp_p, qs))


def dmp_object_trajectory(rng: np.random.Generator, n_frames: int, fps: float, workspace,
                          cfg: DmpConfig = DEFAULT_DMP) -> tuple[np.ndarray, np.ndarray]:
    """``(T_wo (n_frames, 4, 4), twist_b (n_frames, 6))`` at frame times ``k / fps``: a :func:`dmp_object_path`
    over ``[0, (n_frames - 1) / fps]`` sampled at the frames (body twists ``[omega_b; v_b]``, rad/s and m/s)."""
    times = np.arange(n_frames) / float(fps)
    path = dmp_object_path(rng, float(times[-1]) if n_frames > 1 else cfg.segment_s, workspace, cfg)
    return path.at(times)


def waypoint_velocity_changes(path: ObjectPath, fps: float) -> dict[str, np.ndarray]:
    """Frame-to-frame velocity changes of ``path`` sampled at ``fps``: ``|v_k - v_{k-1}|`` of the finite-difference
    velocities ``v_k = (p_{k+1} - p_k) fps`` (linear, m/s) and of the world angular velocities
    ``rotvec(q_{k+1} conj(q_k)) fps`` (rad/s), at the frames nearest the interior waypoints (``"linear_waypoint"``,
    ``"angular_waypoint"``) and at the frames in the middle half of each segment (``"linear_mid"``,
    ``"angular_mid"``), and at all frames 1 .. n-2 (``"linear"``, ``"angular"``, at times ``"t"``, s). An
    acceleration jump at the waypoints shows as waypoint values well above the mid ones."""
    times = np.arange(math.floor((path.t_end - path.t_start) * fps + 1e-9) + 1) / float(fps) + path.t_start
    T, _ = path.at(times)
    q = quat_make_continuous(matrix_to_quat_wxyz(T[:, :3, :3]))
    v = np.diff(T[:, :3, 3], axis=0) * fps
    w = quat_to_rotvec_wxyz(quat_shortest(quat_mul_wxyz(q[1:], quat_conj_wxyz(q[:-1])), np.array([1.0, 0, 0, 0]))) * fps
    dv = np.linalg.norm(np.diff(v, axis=0), axis=1)  # at frames 1 .. n-2
    dw = np.linalg.norm(np.diff(w, axis=0), axis=1)
    frames = np.arange(1, len(times) - 1)
    wp = np.rint((path.waypoint_times[1:-1] - path.t_start) * fps).astype(int)
    wp = wp[(wp >= 1) & (wp <= len(times) - 2)]
    local = (times[frames] - path.t_start) % path.segment_s / path.segment_s
    mid = (local >= 0.25) & (local <= 0.75)
    return {"linear_waypoint": dv[wp - 1], "angular_waypoint": dw[wp - 1], "linear_mid": dv[mid],
            "angular_mid": dw[mid], "linear": dv, "angular": dw, "t": times[frames]}
