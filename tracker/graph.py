"""One track's factor graph on a fixed horizon (GTSAM, built-in C++ factors only).

State per step k (one per associated measurement, at the measurement's time t_k):

* ``X_k = T_wo`` (Pose3): the object pose in the world; perturbations are right (object frame), tangent order
  ``[omega; v]`` (rad, m) as GTSAM's Pose3.
* constant velocity only: ``V_k`` (Vector6) the body twist ``[omega; v]`` of the object (rad/s, m/s, object
  frame), so that a constant twist moves the pose as ``X(t + dt) = X(t) Exp(V dt)`` (a screw motion).

Factors:

* measurement: ``PriorFactorPose3(X_k, T_wc T~_co, Sigma)``, error ``Log(T~_wo^-1 X_k)`` in the object frame
  (the paper's ``Log(T_O^-1 T_C T~_CO)`` up to sign). ``Sigma`` is the paper's covariance model plus the
  camera factor marginalised per track (``covariance.world_measurement_cov``).
* constant pose: ``BetweenFactorPose3(X_{k-1}, X_k, I, Q_pose dt)`` (pose random walk).
* constant velocity: ``WnoaMotionFactorPose3(X_{k-1}, V_{k-1}, X_k, V_k)`` with ``dt = t_k - t_{k-1}``: GTSAM's
  white-noise-on-acceleration prior on SE(3) (Barfoot's constant-velocity Gaussian process), error
  ``[Log(X_{k-1}^-1 X_k) - V_{k-1} dt;  J_r^-1(.) V_k - V_{k-1}]`` (pose by integration of the twist, and the
  paper's velocity-difference residual) with the exact discretised covariance
  ``[Q dt^3/3, Q dt^2/2; Q dt^2/2, Q dt]``, ``Q = diag(accel_noise_r x3, accel_noise_t x3)`` the velocity
  random-walk intensity. Never a stiff constraint: the pose block is the integrated velocity noise.

Conditioning: process noise that scales with dt vanishes for tiny dt (a 1 kHz stream) and a far object's
measurement is very uncertain, and GTSAM's Cholesky then declares the system indeterminant. Both motion factors
therefore have their noise floored at the linked state's largest variance / ``motion.MAX_MOTION_STIFFNESS``
(never binding at 30 Hz with the shipped presets; see there), so the graph is well-posed for any dt > 0.

Two window policies: ``SmootherGraph`` (iSAM2 fixed-lag smoother: states older than the horizon are
marginalised into a linear prior, so nothing is lost and cost is bounded) and ``WindowGraph`` (states older than
the horizon are forgotten: the paper's short-horizon baseline, re-solved in batch each update).

Speed (``SmootherGraph``): the newest state is constrained to the end of iSAM2's elimination order, so it is
the root clique and its marginal covariance (one joint query for pose and twist) is read without Bayes-tree
shortcuts; the older states form a chain below it in time order, so the one leaving the window is a leaf that
iSAM2 marginalises directly. Relinearisation (variables whose linear step exceeds ``relinearize_threshold``)
runs every ``relinearize_skip`` updates of a track, with a per-track phase so that tracks created on the same
frame do not relinearise on the same frame, and only over the newest ``relinearize_skip`` states (older ones
keep their linearisation point), so that a relinearisation step re-eliminates the top of the chain only.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import gtsam
import numpy as np

from tracker.config import TrackerConfig
from tracker.motion import conditioned_pose_noise, conditioned_wnoa_psd, extrapolate_pose

_NEVER = 1 << 30  # iSAM2's own relinearisation period: never (relinearisation is forced per track, see add())


class GraphError(RuntimeError):
    """GTSAM failed on this track (indeterminant system, bad values); the caller resets the track."""


def X(k: int) -> int:
    return gtsam.symbol("x", k)


def V(k: int) -> int:
    return gtsam.symbol("v", k)


def _gaussian(cov: np.ndarray):
    return gtsam.noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=np.float64))


def _diag(cov: np.ndarray):
    return gtsam.noiseModel.Diagonal.Variances(np.ascontiguousarray(np.diag(cov), dtype=np.float64))


@dataclass(frozen=True)
class GraphEstimate:
    """The newest state of a track: time (s), ``T_wo`` 4x4, its 6x6 covariance ``[omega; v]`` (object frame);
    for constant velocity the body twist ``[omega; v]`` (6,) and its 6x6 covariance, else None."""

    t: float
    T_wo: np.ndarray
    cov: np.ndarray
    twist: np.ndarray | None
    cov_twist: np.ndarray | None


class _Base:
    def __init__(self, cfg: TrackerConfig):
        self.cfg = cfg
        self.cv = cfg.motion.model == "constant_velocity"
        self.k = 0
        self.n_states = 0
        self.estimate: GraphEstimate | None = None
        self.n_floored = 0  # motion factors whose noise the conditioning floor raised (see motion.py)

    def _motion_factors(self, k: int, dt: float, ref_cov: np.ndarray) -> list:
        """Factors linking state k-1 to state k, ``dt`` seconds later (floored at ``min_dt``). ``ref_cov``
        (6x6): the covariance of the weakest state the factor links, for the conditioning floor of
        ``motion.MAX_MOTION_STIFFNESS`` (so that a tiny dt cannot make a stiff constraint)."""
        m = self.cfg.motion
        dt = max(dt, m.min_dt)
        if not self.cv:
            cov, floored = conditioned_pose_noise(m, dt, ref_cov)
            factors = [gtsam.BetweenFactorPose3(X(k - 1), X(k), gtsam.Pose3(), _diag(cov))]
        else:
            psd, floored = conditioned_wnoa_psd(m, dt, ref_cov)
            factors = [gtsam.WnoaMotionFactorPose3(gtsam.StateData(X(k - 1), V(k - 1), 0.0),
                                                   gtsam.StateData(X(k), V(k), dt), psd)]
        self.n_floored += floored
        return factors

    def _velocity_prior(self, k: int, twist: np.ndarray | None = None, cov: np.ndarray | None = None):
        m = self.cfg.motion
        if cov is None:
            noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([m.init_velocity_sigma_r] * 3
                                                              + [m.init_velocity_sigma_t] * 3))
        else:
            noise = _gaussian(cov)
        return gtsam.PriorFactorVector(V(k), np.zeros(6) if twist is None else np.asarray(twist, float), noise)

    def _initial_guess(self, dt: float) -> tuple[gtsam.Pose3, np.ndarray | None]:
        est = self.estimate
        T = extrapolate_pose(est.T_wo, est.twist, dt)
        return gtsam.Pose3(T), (None if est.twist is None else np.array(est.twist))


class SmootherGraph(_Base):
    """iSAM2 fixed-lag smoother over the last ``horizon`` states with marginalisation of older ones.

    ``phase``: offset of this track's relinearisation period (e.g. its track id), so that tracks started on
    the same frame relinearise on different frames.
    """

    def __init__(self, cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray, phase: int = 0):
        super().__init__(cfg)
        self.phase = int(phase)
        self._start(t, T_wo, cov, None, None)

    def _new_isam(self) -> gtsam.ISAM2:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.cfg.graph.relinearize_threshold)
        params.relinearizeSkip = _NEVER
        params.findUnusedFactorSlots = True  # reuse slots of marginalised factors: bounded memory
        return gtsam.ISAM2(params)

    def _keys(self, j: int) -> tuple[int, ...]:
        return (X(j), V(j)) if self.cv else (X(j),)

    def _start(self, t, T_wo, cov, twist, cov_twist) -> None:
        """(Re)start the smoother with one state and priors (measurement, or the current marginal on reseed)."""
        try:
            self.isam = self._new_isam()
            self.k = 0
            self.window: deque[int] = deque([0])
            graph = gtsam.NonlinearFactorGraph()
            values = gtsam.Values()
            graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(T_wo), _gaussian(cov)))
            values.insert(X(0), gtsam.Pose3(T_wo))
            if self.cv:
                graph.add(self._velocity_prior(0, twist, cov_twist))
                values.insert(V(0), np.zeros(6) if twist is None else np.asarray(twist, float))
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self._update(graph, values, t, relinearize=False)

    def _update(self, graph, values, t: float, relinearize: bool) -> None:
        keys = self._keys(self.k)
        try:
            params = gtsam.ISAM2UpdateParams()
            # the newest state last in the elimination order: it is the root clique (its marginal is cheap), and
            # older states stay below it in time order, so the one leaving the window is a leaf
            groups = gtsam.KeyGroupMap()
            for key in keys:
                groups.insert2(key, 1)
            params.constrainedKeys = groups
            params.force_relinearize = relinearize
            if relinearize:
                params.noRelinKeys = self._settled_keys()
            isam = self.isam
            isam.update(graph, values, params)
            pose = isam.calculateEstimatePose3(keys[0])
            T = pose.matrix()
            if self.cv:
                twist = np.asarray(isam.calculateEstimateVector(keys[1]), dtype=np.float64)
                joint = isam.jointMarginalCovariance(keys).fullMatrix()  # one query, on the root clique
                cov, cov_twist = joint[:6, :6], joint[6:, 6:]
            else:
                twist = cov_twist = None
                cov = np.asarray(isam.marginalCovariance(keys[0]))
        except (RuntimeError, ValueError) as exc:  # IndeterminantLinearSystem, ValuesKeyDoesNotExist, bad noise
            raise GraphError(str(exc)) from exc
        if not (np.isfinite(T).all() and np.isfinite(cov).all()):
            raise GraphError("non-finite estimate")
        self.n_states += 1
        self._pose = pose
        self.estimate = GraphEstimate(t, T, cov, twist, cov_twist)
        if len(self.window) > self.cfg.graph.horizon:
            self._marginalize_oldest()

    def _settled_keys(self) -> gtsam.KeyList:
        """Keys of the states older than the newest ``relinearize_skip``: they keep their linearisation point, so
        a relinearisation step re-eliminates only the top of the chain. Every state is among the newest at one
        relinearisation step (relinearised there if its step exceeds the threshold); later its estimate moves
        by smoothing corrections only, far inside the linear range of these factors."""
        keys = gtsam.KeyList()
        n_old = len(self.window) - max(1, self.cfg.graph.relinearize_skip)
        for i, j in enumerate(self.window):
            if i >= n_old:
                break
            for key in self._keys(j):
                keys.push_back(key)
        return keys

    def _marginalize_oldest(self) -> None:
        """Marginalise the oldest state into a linear prior on the next one (iSAM2 marginalizeLeaves). Should
        it not be a leaf (not expected with the time-ordered elimination), restart from the newest marginal."""
        leaves = gtsam.KeyList()
        for key in self._keys(self.window.popleft()):
            leaves.push_back(key)
        try:
            self.isam.marginalizeLeaves(leaves)
        except RuntimeError:
            est = self.estimate
            self.n_states -= 1
            self._start(est.t, est.T_wo, est.cov, est.twist, est.cov_twist)

    def _initial_guess(self, dt: float) -> tuple[gtsam.Pose3, np.ndarray | None]:
        est = self.estimate
        if est.twist is None or dt <= 0.0:
            return self._pose, (None if est.twist is None else np.array(est.twist))
        return self._pose.expmap(est.twist * dt), np.array(est.twist)

    def add(self, t: float, T_wo: np.ndarray, cov: np.ndarray) -> GraphEstimate:
        """Add a measurement ``T_wo`` (4x4) with covariance ``cov`` (6x6, object frame) at time ``t`` (s)."""
        est = self.estimate
        if self.k + 1 >= self.cfg.graph.reseed_every:
            self._start(est.t, est.T_wo, est.cov, est.twist, est.cov_twist)
        dt = t - est.t
        k = self.k + 1
        try:
            graph = gtsam.NonlinearFactorGraph()
            values = gtsam.Values()
            # reference: the previous state's marginal (with time-ordered elimination it is what the new
            # factor is eliminated against; it only tightens as measurements accumulate)
            for f in self._motion_factors(k, dt, est.cov):
                graph.add(f)
            graph.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_wo), _gaussian(cov)))
            T0, v0 = self._initial_guess(dt)
            values.insert(X(k), T0)
            if self.cv:
                values.insert(V(k), v0)
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self.k = k
        self.window.append(k)
        skip = max(1, self.cfg.graph.relinearize_skip)
        self._update(graph, values, t, relinearize=(k + self.phase) % skip == 0)
        return self.estimate


class WindowGraph(_Base):
    """The last ``horizon`` states only, older information forgotten; batch Levenberg-Marquardt each update."""

    def __init__(self, cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray, phase: int = 0):
        super().__init__(cfg)
        # each entry: (k, t, measurement factor, motion factors linking k-1 -> k)
        self.states: deque = deque()
        self.values = gtsam.Values()
        self._push(0, t, T_wo, cov, [], gtsam.Pose3(T_wo), np.zeros(6) if self.cv else None)

    def _push(self, k, t, T_wo, cov, motion, T0, v0) -> None:
        try:
            meas = gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_wo), _gaussian(cov))
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self.states.append((k, t, meas, motion))
        self.values.insert(X(k), T0)
        if self.cv:
            self.values.insert(V(k), v0)
        while len(self.states) > self.cfg.graph.horizon:
            k_old = self.states.popleft()[0]
            self.values.erase(X(k_old))
            if self.cv:
                self.values.erase(V(k_old))
        self._solve(t)

    def _solve(self, t: float) -> None:
        graph = gtsam.NonlinearFactorGraph()
        for i, (k, _, meas, motion) in enumerate(self.states):
            graph.add(meas)
            if i == 0:
                if self.cv:
                    graph.add(self._velocity_prior(k))
            else:
                for f in motion:
                    graph.add(f)
        k = self.states[-1][0]
        try:
            params = gtsam.LevenbergMarquardtParams()
            params.setMaxIterations(5)
            result = gtsam.LevenbergMarquardtOptimizer(graph, self.values, params).optimize()
            marg = gtsam.Marginals(graph, result)
            T = result.atPose3(X(k)).matrix()
            cov = marg.marginalCovariance(X(k))
            twist = cov_twist = None
            if self.cv:
                twist = np.asarray(result.atVector(V(k)), dtype=np.float64)
                cov_twist = marg.marginalCovariance(V(k))
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(cov))):
            raise GraphError("non-finite estimate")
        self.values = result
        self.n_states += 1
        cov_v = None if cov_twist is None else np.asarray(cov_twist)
        self.estimate = GraphEstimate(t, T, np.asarray(cov), twist, cov_v)

    def add(self, t: float, T_wo: np.ndarray, cov: np.ndarray) -> GraphEstimate:
        """Add a measurement ``T_wo`` (4x4) with covariance ``cov`` (6x6, object frame) at time ``t`` (s)."""
        dt = t - self.estimate.t
        k = self.states[-1][0] + 1
        T0, v0 = self._initial_guess(dt)
        try:
            # reference: this measurement's covariance, i.e. a single state's information (the batch
            # elimination order is not the time order, so any state of the window can be a chain end)
            motion = self._motion_factors(k, dt, cov)
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self._push(k, t, T_wo, cov, motion, T0, v0)
        return self.estimate


def make_graph(cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray,
               phase: int = 0) -> SmootherGraph | WindowGraph:
    """A new track graph started from one measurement, with the window policy of ``cfg.graph``; ``phase``
    staggers relinearisation across tracks (the track id is a good choice)."""
    cls = SmootherGraph if cfg.graph.marginalize else WindowGraph
    return cls(cfg, t, T_wo, cov, phase)
