"""GTSAM's own fixed-lag smoothers behind the track-graph interface of ``tracker.graph``, for the smoother benchmark.

``GtsamFixedLagGraph(cfg, t, T_wo, cov, phase, batch=False)`` builds exactly the factors of
``tracker.graph.SmootherGraph`` (the same measurement, motion and velocity-prior factors, the same conditioning
floor: it reuses graph.py's factor builders) but leaves the window to ``gtsam.IncrementalFixedLagSmoother``
(iSAM2 inside, GTSAM's marginalisation and ordering constraints) or, with ``batch``,
``gtsam.BatchFixedLagSmoother`` (Levenberg-Marquardt over the window, older states folded into a linear prior).
The smoother's clock is the state index ``k`` with a lag of ``horizon - 1``, so both keep the newest
``horizon`` states, as ``SmootherGraph`` does. Relinearisation is iSAM2's own (``relinearize_skip``, no per-track
phase or settled keys). Not used by the tracker: the benchmark (bench_smoother.py) swaps it in.
"""

from __future__ import annotations

import gtsam
import numpy as np

from tracker.config import TrackerConfig
from tracker.graph import GraphError, GraphEstimate, X, _Base, _gaussian, _motion_state
from tracker.motion_models import MotionState


class GtsamFixedLagGraph(_Base):
    """One track on GTSAM's Incremental- (default) or BatchFixedLagSmoother; see the module docstring."""

    def __init__(self, cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray, phase: int = 0,
                 batch: bool = False):
        super().__init__(cfg)
        self.batch = batch
        self._start(t, T_wo, cov, None)

    def _new_smoother(self):
        lag = float(max(1, self.cfg.graph.horizon) - 1)
        if self.batch:
            params = gtsam.LevenbergMarquardtParams()
            params.setMaxIterations(5)  # as WindowGraph's batch solve
            return gtsam.BatchFixedLagSmoother(lag, params)
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.cfg.graph.relinearize_threshold)
        params.relinearizeSkip = max(1, self.cfg.graph.relinearize_skip)
        params.findUnusedFactorSlots = True
        return gtsam.IncrementalFixedLagSmoother(lag, params)

    def _start(self, t, T_wo, cov, state: MotionState | None) -> None:
        try:
            self.smoother = self._new_smoother()
            self.k = 0
            graph = gtsam.NonlinearFactorGraph()
            values = gtsam.Values()
            graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(T_wo), _gaussian(cov)))
            values.insert(X(0), gtsam.Pose3(T_wo))
            for f in self.model.derivative_priors(0, state):
                graph.add(f)
            for key, value in zip(self.model.keys(0)[1:], self.model.initial_derivatives(state), strict=True):
                values.insert(key, value)
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self._update(graph, values, t)

    def _update(self, graph, values, t: float) -> None:
        keys = self.model.keys(self.k)
        try:
            self.smoother.update(graph, values, {key: float(self.k) for key in keys})
            est = self.smoother.calculateEstimate()
            T = est.atPose3(keys[0]).matrix()
            if self.batch:  # no marginalCovariance on the batch smoother: Marginals on its window
                marg = gtsam.Marginals(self.smoother.getFactors(), est)
                covs = [marg.marginalCovariance(key) for key in keys]
            else:
                covs = [self.smoother.marginalCovariance(key) for key in keys]
            derivs = [np.asarray(est.atVector(key), dtype=np.float64) for key in keys[1:]]
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        cov = np.asarray(covs[0])
        if not (np.isfinite(T).all() and np.isfinite(cov).all()):
            raise GraphError("non-finite estimate")
        self.n_states += 1
        self.estimate = GraphEstimate(t, T, cov, _motion_state(self.model, derivs, [np.asarray(c) for c in covs[1:]]))

    def add(self, t: float, T_wo: np.ndarray, cov: np.ndarray) -> GraphEstimate:
        """Add a measurement ``T_wo`` (4x4) with covariance ``cov`` (6x6, object frame) at time ``t`` (s)."""
        est = self.estimate
        if self.k + 1 >= self.cfg.graph.reseed_every:
            self._start(est.t, est.T_wo, est.cov, est.motion)
        dt = t - est.t
        k = self.k + 1
        try:
            graph = gtsam.NonlinearFactorGraph()
            values = gtsam.Values()
            for f in self._motion_factors(k, dt, est.cov):
                graph.add(f)
            graph.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_wo), _gaussian(cov)))
            T0, d0 = self._initial_guess(dt)
            values.insert(X(k), T0)
            for key, value in zip(self.model.keys(k)[1:], d0, strict=True):
                values.insert(key, value)
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self.k = k
        self._update(graph, values, t)
        return self.estimate
