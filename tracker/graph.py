"""One track's factor graph on a fixed horizon (GTSAM).

Variables per state k (one per associated measurement): the object pose ``X_k = T_wo`` (Pose3) and, for the
constant-velocity model, its body twist ``V_k = [omega; v]`` (Vector6, rad/s, m/s). Factors:

* measurement: ``PriorFactorPose3(X_k, T_wc T~_co, Sigma)``, error ``Log(T~_wo^-1 X_k)`` in the object frame
  (the paper's ``Log(T_O^-1 T_C T~_CO)`` up to sign). ``Sigma`` is the paper's covariance model plus the
  camera factor marginalised per track (``covariance.world_measurement_cov``).
* constant pose: ``BetweenFactorPose3(X_{k-1}, X_k, I, Q_pose dt)``.
* constant velocity: ``BetweenFactorVector(V_{k-1}, V_k, 0, Q_v dt)`` (the paper's velocity-difference residual)
  and the integration factor ``Log((X_{k-1} Exp(V_k dt))^-1 X_k)`` with the integrated, non-stiff noise
  ``q dt^3 / 3`` (a small Python factor with analytic Jacobians: GTSAM has no built-in Pose3+twist factor).

Two window policies: ``SmootherGraph`` (iSAM2 fixed-lag smoother: states older than the horizon are
marginalised into a linear prior, so nothing is lost and cost is bounded) and ``WindowGraph`` (states older than
the horizon are forgotten: the paper's short-horizon baseline, re-solved in batch each update).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import gtsam
import numpy as np

from tracker.config import TrackerConfig
from tracker.motion import extrapolate_pose, integration_noise, pose_noise, velocity_noise


class GraphError(RuntimeError):
    """GTSAM failed on this track (indeterminant system, bad values); the caller resets the track."""


def X(k: int) -> int:
    return gtsam.symbol("x", k)


def V(k: int) -> int:
    return gtsam.symbol("v", k)


def _integration_error(dt: float):
    """Error function of the constant-velocity integration factor on keys (X_{k-1}, V_k, X_k).

    e = Log(E), E = (X_{k-1} Exp(V_k dt))^-1 X_k; Jacobians for right perturbations:
    de/dX_{k-1} = -Jr^-1(e) Ad(X_k^-1 X_{k-1}), de/dV_k = -Jr^-1(e) Ad(E^-1) Jr(V_k dt) dt, de/dX_k = Jr^-1(e).
    """

    def error(this, values, H):
        k1, kv, k2 = this.keys()
        X1 = values.atPose3(k1)
        xi = values.atVector(kv) * dt
        X2 = values.atPose3(k2)
        E = X1.compose(gtsam.Pose3.Expmap(xi)).between(X2)
        e = gtsam.Pose3.Logmap(E)
        if H is not None:
            Jinv = gtsam.Pose3.LogmapDerivative(e)
            H[0] = -Jinv @ X2.between(X1).AdjointMap()
            H[1] = -(Jinv @ E.inverse().AdjointMap() @ gtsam.Pose3.ExpmapDerivative(xi)) * dt
            H[2] = Jinv
        return e

    return error


def _gaussian(cov: np.ndarray):
    return gtsam.noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=np.float64))


def _diag(cov: np.ndarray):
    return gtsam.noiseModel.Diagonal.Variances(np.ascontiguousarray(np.diag(cov), dtype=np.float64))


@dataclass(frozen=True)
class GraphEstimate:
    """The newest state of a track: time (s), ``T_wo`` 4x4, its 6x6 covariance ``[omega; v]`` (object frame);
    for constant velocity the body twist (6,) and its 6x6 covariance, else None."""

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

    def _motion_factors(self, k: int, dt: float) -> list:
        m = self.cfg.motion
        dt = max(dt, m.min_dt)
        if not self.cv:
            return [gtsam.BetweenFactorPose3(X(k - 1), X(k), gtsam.Pose3(), _diag(pose_noise(m, dt)))]
        return [gtsam.BetweenFactorVector(V(k - 1), V(k), np.zeros(6), _diag(velocity_noise(m, dt))),
                gtsam.CustomFactor(_diag(integration_noise(m, dt)), [X(k - 1), V(k), X(k)], _integration_error(dt))]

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
    """iSAM2 fixed-lag smoother over the last ``horizon`` states with marginalisation of older ones."""

    def __init__(self, cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray):
        super().__init__(cfg)
        self._start(t, T_wo, cov, None, None)

    def _new_smoother(self):
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.cfg.graph.relinearize_threshold)
        params.relinearizeSkip = 10
        params.findUnusedFactorSlots = True  # reuse slots of marginalised factors: bounded memory
        return gtsam.IncrementalFixedLagSmoother(self.cfg.graph.horizon - 0.5, params)

    def _start(self, t, T_wo, cov, twist, cov_twist) -> None:
        """(Re)start the smoother with one state and priors (measurement, or the current marginal on reseed)."""
        self.smoother = self._new_smoother()
        self.k = 0
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        stamps = gtsam.FixedLagSmootherKeyTimestampMap()
        graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(T_wo), _gaussian(cov)))
        values.insert(X(0), gtsam.Pose3(T_wo))
        stamps.insert((X(0), 0.0))
        if self.cv:
            graph.add(self._velocity_prior(0, twist, cov_twist))
            values.insert(V(0), np.zeros(6) if twist is None else np.asarray(twist, float))
            stamps.insert((V(0), 0.0))
        self._update(graph, values, stamps, t)

    def _update(self, graph, values, stamps, t: float) -> None:
        try:
            self.smoother.update(graph, values, stamps)
            k = self.k
            T = self.smoother.calculateEstimatePose3(X(k)).matrix()
            isam = self.smoother.getISAM2()
            cov = isam.marginalCovariance(X(k))
            twist = cov_twist = None
            if self.cv:
                twist = np.asarray(self.smoother.calculateEstimateVector(V(k)), dtype=np.float64)
                cov_twist = isam.marginalCovariance(V(k))
        except RuntimeError as exc:  # gtsam's IndeterminantLinearSystem, ValuesKeyDoesNotExist, ...
            raise GraphError(str(exc)) from exc
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(cov))):
            raise GraphError("non-finite estimate")
        self.n_states += 1
        cov_v = None if cov_twist is None else np.asarray(cov_twist)
        self.estimate = GraphEstimate(t, T, np.asarray(cov), twist, cov_v)

    def add(self, t: float, T_wo: np.ndarray, cov: np.ndarray) -> GraphEstimate:
        """Add a measurement ``T_wo`` (4x4) with covariance ``cov`` (6x6, object frame) at time ``t`` (s)."""
        est = self.estimate
        if self.k + 1 >= self.cfg.graph.reseed_every:
            self._start(est.t, est.T_wo, est.cov, est.twist, est.cov_twist)
        dt = t - est.t
        k = self.k + 1
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        stamps = gtsam.FixedLagSmootherKeyTimestampMap()
        for f in self._motion_factors(k, dt):
            graph.add(f)
        graph.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_wo), _gaussian(cov)))
        T0, v0 = self._initial_guess(dt)
        values.insert(X(k), T0)
        stamps.insert((X(k), float(k)))
        if self.cv:
            values.insert(V(k), v0)
            stamps.insert((V(k), float(k)))
        self.k = k
        self._update(graph, values, stamps, t)
        return self.estimate


class WindowGraph(_Base):
    """The last ``horizon`` states only, older information forgotten; batch Levenberg-Marquardt each update."""

    def __init__(self, cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray):
        super().__init__(cfg)
        # each entry: (k, t, measurement factor, motion factors linking k-1 -> k)
        self.states: deque = deque()
        self.values = gtsam.Values()
        self._push(0, t, T_wo, cov, [], gtsam.Pose3(T_wo), np.zeros(6) if self.cv else None)

    def _push(self, k, t, T_wo, cov, motion, T0, v0) -> None:
        meas = gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_wo), _gaussian(cov))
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
        except RuntimeError as exc:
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
        self._push(k, t, T_wo, cov, self._motion_factors(k, dt), T0, v0)
        return self.estimate


def make_graph(cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray) -> SmootherGraph | WindowGraph:
    """A new track graph started from one measurement, with the window policy of ``cfg.graph``."""
    cls = SmootherGraph if cfg.graph.marginalize else WindowGraph
    return cls(cfg, t, T_wo, cov)
