"""One track's factor graph on a fixed horizon (GTSAM, built-in C++ factors only).

State per step k (one per associated measurement, at the measurement's time t_k):

* ``X_k = T_wo`` (Pose3): the object pose in the world; perturbations are right (object frame), tangent order
  ``[omega; v]`` (rad, m) as GTSAM's Pose3.
* the motion model's derivatives (``tracker.motion_models``), one Vector6 each in the object frame: none for
  constant pose; ``V_k`` the body twist ``[omega; v]`` (rad/s, m/s) for constant velocity, so that a constant
  twist moves the pose as ``X(t + dt) = X(t) Exp(V dt)`` (a screw motion); ``V_k`` and its rate ``A_k`` for
  constant acceleration.

Factors:

* measurement: ``PriorFactorPose3(X_k, T_wc T~_co, Sigma)``, error ``Log(T~_wo^-1 X_k)`` in the object frame
  (the paper's ``Log(T_O^-1 T_C T~_CO)`` up to sign). ``Sigma`` is the paper's covariance model plus the
  camera factor marginalised per track (``covariance.world_measurement_cov``).
* motion: the model's factors between consecutive states, ``dt = t_k - t_{k-1}`` apart (constant pose: a pose
  random walk ``BetweenFactorPose3``; constant velocity: GTSAM's ``WnoaMotionFactorPose3``; constant
  acceleration: a white-noise-on-jerk ``CustomFactor``; see each model's module), and a prior on the
  derivatives of a track's first state.

Conditioning: process noise that scales with dt vanishes for tiny dt (a 1 kHz stream) and a far object's
measurement is very uncertain, and GTSAM's Cholesky then declares the system indeterminant. Every motion factor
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
``add_many`` updates many tracks at once, step by step across them (every track's factors, then every iSAM2
update, ...): the same calls per track as ``add``, faster because each step's code stays in the CPU's caches.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import gtsam
import numpy as np

from tracker.config import TrackerConfig
from tracker.motion_models import MotionState, motion_model
from tracker.motion_models.base import POSE_SYMBOL

_NO_INDICES: list[int] = []  # no factor removed by an update
_sum = np.add.reduce
_NEVER = 1 << 30  # iSAM2's own relinearisation period: never (relinearisation is forced per track, see add())


class GraphError(RuntimeError):
    """GTSAM failed on this track (indeterminant system, bad values); the caller resets the track."""


def X(k: int) -> int:
    """Key of the pose of state ``k``."""
    return gtsam.symbol(POSE_SYMBOL, k)


def V(k: int) -> int:
    """Key of the twist of state ``k`` (constant velocity and acceleration)."""
    return gtsam.symbol("v", k)


_covariance_noise = gtsam.noiseModel.Gaussian.Covariance


def _gaussian(cov: np.ndarray):
    return _covariance_noise(np.asarray(cov, dtype=np.float64))


@dataclass(frozen=True)
class GraphEstimate:
    """The newest state of a track: time (s), ``T_wo`` 4x4, its 6x6 covariance ``[omega; v]`` (object frame);
    ``motion``: the motion model's snapshot fields (e.g. ``twist`` (6,) and ``cov_twist`` (6, 6); empty for
    constant pose)."""

    t: float
    T_wo: np.ndarray
    cov: np.ndarray
    motion: MotionState

    @property
    def twist(self) -> np.ndarray | None:
        """The body twist ``[omega; v]`` (rad/s, m/s), None when the model has none."""
        return self.motion.get("twist")

    @property
    def cov_twist(self) -> np.ndarray | None:
        return self.motion.get("cov_twist")


def _motion_state(model, derivs, covs) -> dict[str, np.ndarray]:
    """Snapshot fields from the estimated derivatives and their marginal covariances."""
    out = {}
    for (name, cov_field), d, c in zip(model.field_pairs, derivs, covs, strict=True):
        out[name], out[cov_field] = d, c
    return out


class _Base:
    def __init__(self, cfg: TrackerConfig):
        self.cfg = cfg
        self.model = motion_model(cfg.motion)
        self.k = 0
        self.n_states = 0
        self.estimate: GraphEstimate | None = None
        self.n_floored = 0  # motion factors whose noise the conditioning floor raised (see motion.py)

    def _motion_factors(self, k: int, dt: float, ref_cov: np.ndarray, keys: tuple[int, ...] | None = None) -> list:
        """Factors linking state k-1 to state k, ``dt`` seconds later (floored at ``min_dt``). ``ref_cov``
        (6x6): the covariance of the weakest state the factor links, for the conditioning floor of
        ``motion.MAX_MOTION_STIFFNESS`` (so that a tiny dt cannot make a stiff constraint)."""
        dt = max(dt, self.cfg.motion.min_dt)
        factors, floored = self.model.motion_factors(self.model.keys(k - 1), keys or self.model.keys(k), dt, ref_cov)
        self.n_floored += floored
        return factors

    def _initial_guess(self, dt: float) -> tuple[gtsam.Pose3, tuple[np.ndarray, ...]]:
        est = self.estimate
        model = self.model
        T = model.extrapolate_pose(est.T_wo, est.motion, dt)
        return gtsam.Pose3(T), model.extrapolate_derivatives(model.derivatives_of(est.motion), dt)


class SmootherGraph(_Base):
    """iSAM2 fixed-lag smoother over the last ``horizon`` states with marginalisation of older ones.

    ``phase``: offset of this track's relinearisation period (e.g. its track id), so that tracks started on
    the same frame relinearise on different frames.
    """

    def __init__(self, cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray, phase: int = 0):
        super().__init__(cfg)
        self.phase = int(phase)
        g = cfg.graph
        self._horizon, self._reseed_every, self._relin_skip = g.horizon, g.reseed_every, max(1, g.relinearize_skip)
        self._min_dt = cfg.motion.min_dt
        self._key_bases = self.model.key_bases
        self._start(t, T_wo, cov, None)

    def _new_isam(self) -> gtsam.ISAM2:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.cfg.graph.relinearize_threshold)
        params.relinearizeSkip = _NEVER
        params.findUnusedFactorSlots = True  # reuse slots of marginalised factors: bounded memory
        return gtsam.ISAM2(params)

    def _keys(self, j: int) -> tuple[int, ...]:
        return self.model.keys(j)

    def _start(self, t, T_wo, cov, state: MotionState | None) -> None:
        """(Re)start the smoother with one state and priors (measurement, or the current marginal on reseed)."""
        try:
            self.isam = self._new_isam()
            self.k = 0
            self.window: deque[int] = deque([0])
            self._times: deque[float] = deque([float(t)])  # each window state's time (s)
            graph = gtsam.NonlinearFactorGraph()
            values = gtsam.Values()
            graph.add(gtsam.PriorFactorPose3(X(0), gtsam.Pose3(T_wo), _gaussian(cov)))
            values.insert(X(0), gtsam.Pose3(T_wo))
            for f in self.model.derivative_priors(0, state):
                graph.add(f)
            for key, value in zip(self._keys(0)[1:], self.model.initial_derivatives(state), strict=True):
                values.insert(key, value)
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self._update(graph, values, t, relinearize=False)

    def _update(self, graph, values, t: float, relinearize: bool, keys: tuple[int, ...] | None = None) -> None:
        keys = keys or self._keys(self.k)
        self._solve(graph, values, relinearize, keys)
        self._read(t, keys)
        self._trim()

    # The three steps of an update, separate so that add_many can run each over many tracks in turn.
    def _solve(self, graph, values, relinearize: bool, keys: tuple[int, ...]) -> None:
        try:
            # the newest state last in the elimination order: it is the root clique (its marginal is cheap), and
            # older states stay below it in time order, so the one leaving the window is a leaf
            groups = gtsam.KeyGroupMap()
            for key in keys:
                groups.insert2(key, 1)
            # update's keyword overload builds the same ISAM2UpdateParams in C++ (fewer Python calls)
            self.isam.update(graph, values, _NO_INDICES, groups, self._settled_keys() if relinearize else None,
                             None, relinearize)
        except (RuntimeError, ValueError) as exc:  # IndeterminantLinearSystem, ValuesKeyDoesNotExist, bad noise
            raise GraphError(str(exc)) from exc

    def _read(self, t: float, keys: tuple[int, ...]) -> None:
        isam = self.isam
        try:
            pose = isam.calculateEstimatePose3(keys[0])
            T = pose.matrix()
            if len(keys) > 1:
                derivs = [isam.calculateEstimateVector(key) for key in keys[1:]]  # float64 arrays
                joint = isam.jointMarginalCovariance(keys).fullMatrix()  # one query, on the root clique
                cov = joint[:6, :6]
            else:
                derivs = joint = None
                cov = np.asarray(isam.marginalCovariance(keys[0]))
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        # a finite sum means finite entries; only a NaN/inf (or an overflowing sum) takes the exact check
        # (np.add.reduce over every entry is what .sum() calls)
        if not math.isfinite(_sum(T, None) + _sum(cov, None)) and not (np.isfinite(T).all() and np.isfinite(cov).all()):
            raise GraphError("non-finite estimate")
        self.n_states += 1
        self._pose = pose
        motion = {}
        if derivs:
            # = _motion_state(model, derivs, the joint's diagonal blocks), without the intermediate lists
            for i, (name, cov_field) in enumerate(self.model.field_pairs, 1):
                motion[name] = derivs[i - 1]
                motion[cov_field] = joint[6 * i:6 * i + 6, 6 * i:6 * i + 6]
        self._derivs = derivs or ()
        self.estimate = GraphEstimate(t, T, cov, motion)

    def _trim(self) -> None:
        if len(self.window) > self._horizon:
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
        self._times.popleft()
        for key in self._keys(self.window.popleft()):
            leaves.push_back(key)
        try:
            self.isam.marginalizeLeaves(leaves)
        except RuntimeError:
            est = self.estimate
            self.n_states -= 1
            self._start(est.t, est.T_wo, est.cov, est.motion)

    def _initial_guess(self, dt: float) -> tuple[gtsam.Pose3, tuple[np.ndarray, ...]]:
        return self.model.extrapolate_pose3(self._pose, self._derivs, dt)

    def add(self, t: float, T_wo: np.ndarray, cov: np.ndarray) -> GraphEstimate:
        """Add a measurement ``T_wo`` (4x4) with covariance ``cov`` (6x6, object frame) at time ``t`` (s)."""
        graph, values, relinearize, keys = self._prepare(t, T_wo, cov)
        self._update(graph, values, t, relinearize, keys)
        return self.estimate

    def _prepare(self, t: float, T_wo: np.ndarray, cov: np.ndarray) -> tuple:
        """The new state's factors and initial values: (graph, values, relinearize, keys) for ``_update``."""
        est = self.estimate
        if self.k + 1 >= self._reseed_every:
            self._start(est.t, est.T_wo, est.cov, est.motion)
        dt = t - est.t
        k = self.k + 1
        model = self.model
        keys = tuple([base | k for base in self._key_bases])
        try:
            graph = gtsam.NonlinearFactorGraph()
            values = gtsam.Values()
            # reference: the previous state's marginal (with time-ordered elimination it is what the new
            # factor is eliminated against; it only tightens as measurements accumulate)
            factors, floored = model.motion_factors(tuple([base | self.k for base in self._key_bases]), keys,
                                                    max(dt, self._min_dt), est.cov)
            self.n_floored += floored
            for f in factors:
                graph.add(f)
            graph.add(gtsam.PriorFactorPose3(keys[0], gtsam.Pose3(T_wo), _gaussian(cov)))
            T0, d0 = model.extrapolate_pose3(self._pose, self._derivs, dt)
            values.insert(j=keys[0], pose3=T0)  # by keyword: pybind skips the other overloads' conversions
            for key, value in zip(keys[1:], d0, strict=True):
                values.insert(key, value)
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self.k = k
        self.window.append(k)
        self._times.append(float(t))
        return graph, values, (k + self.phase) % self._relin_skip == 0, keys

    def window_poses(self) -> list[tuple[float, np.ndarray]]:
        """(time s, smoothed pose T_wo 4x4) of every state in the window, oldest first: each state's estimate
        given every measurement so far, later ones included (what a smoother with look-ahead would output)."""
        isam = self.isam
        try:
            return [(t, isam.calculateEstimatePose3(self._keys(j)[0]).matrix())
                    for j, t in zip(self.window, self._times, strict=True)]
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc


def add_many(graphs: Sequence[SmootherGraph | WindowGraph], t: float, T_wo: Sequence[np.ndarray],
             covs: Sequence[np.ndarray]) -> list[GraphEstimate | GraphError]:
    """``graphs[i].add(t, T_wo[i], covs[i])`` for every i: the new estimate, or the ``GraphError`` that add
    raised (that graph is then left as add leaves it). The same results as the calls one after another (each
    graph is its own iSAM2), computed step by step across the graphs: every graph's factors, then every
    iSAM2 update, then every estimate and marginal, then every marginalisation, so that each step's code
    runs many times in a row while it is in the CPU caches (BENCHMARKS.md, tracker section)."""
    out: list = [None] * len(graphs)
    staged = []
    for i, (g, T, c) in enumerate(zip(graphs, T_wo, covs, strict=True)):
        try:
            if isinstance(g, SmootherGraph):
                staged.append((i, g, g._prepare(t, T, c)))
            else:  # a batch solve per graph: nothing to interleave
                out[i] = g.add(t, T, c)
        except GraphError as exc:
            out[i] = exc
    for step in range(3):
        kept = []
        for item in staged:
            i, g, (graph, values, relinearize, keys) = item
            try:
                if step == 0:
                    g._solve(graph, values, relinearize, keys)
                elif step == 1:
                    g._read(t, keys)
                else:
                    g._trim()
                    out[i] = g.estimate
            except GraphError as exc:
                out[i] = exc
                continue
            kept.append(item)
        staged = kept
    return out


class WindowGraph(_Base):
    """The last ``horizon`` states only, older information forgotten; batch Levenberg-Marquardt each update."""

    def __init__(self, cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray, phase: int = 0):
        super().__init__(cfg)
        # each entry: (k, t, measurement factor, motion factors linking k-1 -> k)
        self.states: deque = deque()
        self.values = gtsam.Values()
        self._push(0, t, T_wo, cov, [], gtsam.Pose3(T_wo), self.model.initial_derivatives())

    def _push(self, k, t, T_wo, cov, motion, T0, d0) -> None:
        try:
            meas = gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_wo), _gaussian(cov))
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self.states.append((k, t, meas, motion))
        for key, value in zip(self.model.keys(k), (T0, *d0), strict=True):
            self.values.insert(key, value)
        while len(self.states) > self.cfg.graph.horizon:
            k_old = self.states.popleft()[0]
            for key in self.model.keys(k_old):
                self.values.erase(key)
        self._solve(t)

    def _solve(self, t: float) -> None:
        graph = gtsam.NonlinearFactorGraph()
        for i, (k, _, meas, motion) in enumerate(self.states):
            graph.add(meas)
            if i == 0:
                for f in self.model.derivative_priors(k):
                    graph.add(f)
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
            keys = self.model.keys(k)[1:]
            derivs = [np.asarray(result.atVector(key), dtype=np.float64) for key in keys]
            blocks = [np.asarray(marg.marginalCovariance(key)) for key in keys]
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(cov))):
            raise GraphError("non-finite estimate")
        self.values = result
        self.n_states += 1
        self.estimate = GraphEstimate(t, T, np.asarray(cov), _motion_state(self.model, derivs, blocks))

    def window_poses(self) -> list[tuple[float, np.ndarray]]:
        """(time s, pose T_wo 4x4) of every state in the window, oldest first, from the last solve."""
        return [(float(t), self.values.atPose3(X(k)).matrix()) for k, t, _, _ in self.states]

    def add(self, t: float, T_wo: np.ndarray, cov: np.ndarray) -> GraphEstimate:
        """Add a measurement ``T_wo`` (4x4) with covariance ``cov`` (6x6, object frame) at time ``t`` (s)."""
        dt = t - self.estimate.t
        k = self.states[-1][0] + 1
        T0, d0 = self._initial_guess(dt)
        try:
            # reference: this measurement's covariance, i.e. a single state's information (the batch
            # elimination order is not the time order, so any state of the window can be a chain end)
            motion = self._motion_factors(k, dt, cov)
        except (RuntimeError, ValueError) as exc:
            raise GraphError(str(exc)) from exc
        self._push(k, t, T_wo, cov, motion, T0, d0)
        return self.estimate


def make_graph(cfg: TrackerConfig, t: float, T_wo: np.ndarray, cov: np.ndarray,
               phase: int = 0) -> SmootherGraph | WindowGraph:
    """A new track graph started from one measurement, with the window policy of ``cfg.graph``; ``phase``
    staggers relinearisation across tracks (the track id is a good choice)."""
    cls = SmootherGraph if cfg.graph.marginalize else WindowGraph
    return cls(cfg, t, T_wo, cov, phase)
