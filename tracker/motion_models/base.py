"""The motion-model interface: what the factor graph, association and ``predict`` need of a motion model.

A model's state is the pose ``X_k = T_wo`` plus ``derivatives``: 6-vectors in the object (body) frame, tangent
order ``[omega; v]`` (e.g. the twist, then its rate), one GTSAM Vector6 variable each. Everything generic over
that list (keys, priors of a new track, reading estimates, snapshot fields, extrapolation of the pose along
:meth:`MotionModel.increment`) is here; a model supplies its factors, its increment, how its derivatives
propagate, its process noise and its covariance growth. A new model is one new file with a subclass and one
line in :data:`tracker.motion_models.MOTION_MODELS`.

Snapshot fields: per derivative ``NAME`` the estimate ``NAME`` (6,) and its marginal covariance ``cov_NAME``
(6, 6); these travel in ``GraphEstimate.motion``, ``TrackSnapshot.motion``, ``SnapshotBatch.motion`` and the
RealtimeTracker's shared-memory records.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, ClassVar

import gtsam
import numpy as np

from posecore.geometry import se3_exp_batch

if TYPE_CHECKING:
    from tracker.config import MotionConfig

POSE_SYMBOL = "x"  # GTSAM symbol character of the pose variables (graph.X)
MotionState = Mapping[str, np.ndarray]  # snapshot fields of one track (or of many, stacked)
_DIAG = np.arange(6)


def cov_name(derivative: str) -> str:
    """Snapshot field of a derivative's marginal covariance."""
    return f"cov_{derivative}"


class MotionModel(ABC):
    """One motion model (see the module docstring). ``cfg``: the tracker's ``MotionConfig``."""

    name: ClassVar[str]
    derivatives: ClassVar[tuple[str, ...]] = ()  # 6-vector state variables beyond the pose, in order
    symbols: ClassVar[str] = ""  # one GTSAM symbol character per derivative

    def __init__(self, cfg: MotionConfig):
        self.cfg = cfg
        # gtsam.Symbol(c, k) is the key (ord(c) << 56) | k: computed here, the update path asks for keys often
        self.key_bases = tuple(ord(c) << 56 for c in POSE_SYMBOL + self.symbols)
        self.field_pairs = tuple((d, cov_name(d)) for d in self.derivatives)  # (derivative, its covariance field)

    # ----------------------------------------------------------------- state layout
    @classmethod
    def snapshot_fields(cls) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """(name, shape) of every snapshot field: each derivative and its covariance."""
        return tuple(f for d in cls.derivatives for f in ((d, (6,)), (cov_name(d), (6, 6))))

    def keys(self, k: int) -> tuple[int, ...]:
        """GTSAM keys of state ``k``: the pose first, then the derivatives."""
        return tuple([base | k for base in self.key_bases])

    def init_sigmas(self) -> tuple[np.ndarray, ...]:
        """(6,) prior sigmas ``[omega; v]`` of each derivative of a new track (its mean is zero)."""
        return ()

    def derivative_priors(self, k: int, state: MotionState | None = None) -> list:
        """Priors on the derivatives of state ``k``: zero mean with :meth:`init_sigmas` for a new track, or the
        estimates and marginal covariances of ``state`` (a reseed)."""
        factors = []
        sigmas = self.init_sigmas()
        for i, (name, key) in enumerate(zip(self.derivatives, self.keys(k)[1:], strict=True)):
            if state is None:
                factors.append(gtsam.PriorFactorVector(key, np.zeros(6), gtsam.noiseModel.Diagonal.Sigmas(sigmas[i])))
            else:
                noise = gtsam.noiseModel.Gaussian.Covariance(np.asarray(state[cov_name(name)], dtype=np.float64))
                factors.append(gtsam.PriorFactorVector(key, np.asarray(state[name], float), noise))
        return factors

    def initial_derivatives(self, state: MotionState | None = None) -> tuple[np.ndarray, ...]:
        """Initial values of the derivatives of a (re)started track: zero, or those of ``state``."""
        if state is None:
            return tuple(np.zeros(6) for _ in self.derivatives)
        return tuple(np.asarray(state[d], float) for d in self.derivatives)

    def derivatives_of(self, state: MotionState) -> tuple[np.ndarray, ...]:
        return tuple(state[d] for d in self.derivatives)

    # ----------------------------------------------------------------- the model
    @abstractmethod
    def motion_factors(self, keys_prev: tuple[int, ...], keys: tuple[int, ...], dt: float,
                       ref_cov: np.ndarray) -> tuple[list, bool]:
        """Factors linking state ``keys_prev`` to state ``keys``, ``dt`` seconds later (``dt >= min_dt``), with
        the process noise floored against ``ref_cov`` (6x6, the weakest linked state's pose covariance; see
        ``motion.MAX_MOTION_STIFFNESS``). Returns (factors, whether the floor bound)."""

    def increment(self, derivs: Sequence[np.ndarray], dt: float | np.ndarray) -> np.ndarray | None:
        """Body-frame tangent ``[omega; v]`` of the motion over ``dt``: ``T(t + dt) = T(t) Exp(increment)``;
        None for a model without derivatives. ``derivs`` and ``dt`` broadcast ((6,) and a float, or (n, 6) and
        (n, 1))."""
        return None

    def propagate(self, derivs: Sequence[np.ndarray], dt: float | np.ndarray) -> tuple[np.ndarray, ...]:
        """The derivatives ``dt`` later (new arrays); broadcasting as :meth:`increment`."""
        return tuple(np.array(d) for d in derivs)

    @abstractmethod
    def growth(self, dt: float | np.ndarray) -> tuple[tuple[float | np.ndarray, ...], np.ndarray]:
        """Covariance growth while unseen for ``dt`` (float or (n,) array): the coefficient of each derivative's
        covariance and the (..., 6) diagonal process noise, so that ``cov(t + dt) = cov + sum_i coef_i cov_i +
        diag(noise)`` (correlations between the pose and its derivatives neglected, as the paper does)."""

    # ----------------------------------------------------------------- extrapolation (generic)
    def extrapolate_pose(self, T_wo: np.ndarray, state: MotionState, dt: float) -> np.ndarray:
        """4x4 pose ``dt`` seconds after ``T_wo`` (unchanged for ``dt <= 0``)."""
        if dt <= 0.0 or not self.derivatives:
            return T_wo
        xi = self.increment([np.asarray(state[d], dtype=np.float64) for d in self.derivatives], dt)
        return T_wo @ gtsam.Pose3.Expmap(xi).matrix()  # = se3_exp, in C++

    def extrapolate_poses(self, T_wo: np.ndarray, derivs: Sequence[np.ndarray], dt: np.ndarray) -> np.ndarray:
        """:meth:`extrapolate_pose` of n tracks ((n, 4, 4) poses, each derivative stacked (n, 6), (n,) dt), equal
        to it row for row: the same increments (element-wise, stacked), GTSAM's ``Expmap`` of each and one
        stacked product (numpy multiplies each 4x4 pair as it does one alone); rows with ``dt <= 0`` unchanged."""
        if not self.derivatives:
            return T_wo
        dt = np.asarray(dt, dtype=np.float64)
        expmap = gtsam.Pose3.Expmap
        T = T_wo @ np.array([expmap(x).matrix() for x in self.increment(list(derivs), dt[:, None])])
        still = dt <= 0.0
        if still.any():
            T[still] = T_wo[still]
        return T

    def extrapolate_derivatives(self, derivs: Sequence[np.ndarray], dt: float) -> tuple[np.ndarray, ...]:
        """The derivatives ``dt`` later (copies, unchanged for ``dt <= 0``)."""
        if dt <= 0.0:
            return tuple(np.array(d) for d in derivs)
        return self.propagate(derivs, dt)

    def extrapolate_pose3(self, pose: gtsam.Pose3, derivs: Sequence[np.ndarray],
                          dt: float) -> tuple[gtsam.Pose3, tuple[np.ndarray, ...]]:
        """(pose, derivatives) ``dt`` later, as GTSAM values: the initial guess of the next state."""
        if dt <= 0.0 or not self.derivatives:
            return pose, self.extrapolate_derivatives(derivs, dt)
        return pose.expmap(self.increment(derivs, dt)), self.propagate(derivs, dt)

    def extrapolate_cov(self, cov: np.ndarray, state: MotionState, dt: float) -> np.ndarray:
        """6x6 pose covariance ``dt`` seconds later (unchanged for ``dt <= 0``)."""
        if dt <= 0.0:
            return cov
        coefs, noise = self.growth(dt)
        out = cov
        for name, c in zip(self.derivatives, coefs, strict=True):
            out = out + state[cov_name(name)] * c
        return out + np.diag(noise)

    def extrapolate_batch(self, T_wo: np.ndarray, cov: np.ndarray, motion: MotionState,
                          dt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`extrapolate_pose` and :meth:`extrapolate_cov` for n tracks at once ((n, 4, 4) poses, (n, 6, 6)
        covariances, stacked snapshot fields, (n,) dt; rows with ``dt <= 0`` unchanged), and the (n, 6) twists
        at the new time (zero without a twist). Inputs are not modified (returned as they are when none
        moves)."""
        derivs = self.derivatives_of(motion)
        dt = np.maximum(np.asarray(dt, dtype=np.float64), 0.0)
        move = dt > 0.0
        every = bool(move.all())  # the 1 kHz case: no boolean indexing (its copies cost more than the maths)
        T = T_wo
        if derivs and move.any():
            if every:
                T = T_wo @ se3_exp_batch(self.increment(list(derivs), dt[:, None]))
            else:
                T = np.array(T_wo, dtype=np.float64)
                T[move] = T_wo[move] @ se3_exp_batch(self.increment([d[move] for d in derivs], dt[move, None]))
        out = cov
        if move.any():
            coefs, noise = self.growth(dt)
            out = np.array(cov, dtype=np.float64)
            for name, c in zip(self.derivatives, coefs, strict=True):
                if every:
                    out += motion[cov_name(name)] * c[:, None, None]
                else:
                    out[move] += motion[cov_name(name)][move] * c[move][:, None, None]
            out[:, _DIAG, _DIAG] += noise
        if not derivs:
            twist = np.zeros((len(dt), 6))
        elif len(derivs) == 1:
            twist = derivs[0]
        else:
            twist = self.propagate(derivs, dt[:, None])[0]
        return T, out, twist
