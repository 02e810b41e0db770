"""Smooth random functions of an object's orientation relative to the line of sight (``temporal.process: view``).

A real per-frame estimator is a deterministic function of the image: seen again from (nearly) the same view, an
object gets (nearly) the same error. :class:`RandomViewField` models that as a Gaussian random field on SO(3),
drawn once per object instance and evaluated at each frame's view ``R_vo`` (the object's orientation in frame C',
whose z axis is the ray from the camera to the object, ``posecore.geometry.ray_frame``; it holds the viewing direction
in the object frame and the in-plane rotation about the ray, and nothing about the distance or the image position).

Kernel: the view is embedded as the three C' axes expressed in the object frame (the rows of ``R_vo``), the
viewing direction scaled by ``1 / l_d`` and the two in-plane axes by ``1 / l_r``; the field has a Matern kernel
``k(|x1 - x2|)`` of smoothness ``nu`` (``ViewField.nu``) in that embedding, scaled so that ``k(1) = 1/e``
(``nu = 0.5``: the exponential ``exp(-r)``, rough at small view changes; ``nu = 1.5``: ``(1 + a r) exp(-a r)``,
flat at zero, what a deterministic function of a smoothly changing image gives). For two views differing by a
rotation of ``phi`` about an axis ``n`` (in C'), the squared distance is ``4 sin^2(phi / 2) sum_i w_i (1 -
n_i^2)``: a tilt of the viewing direction by ``dtheta`` gives ``r = dtheta / view_deg`` and an in-plane
rotation by ``dpsi`` gives ``r = dpsi / roll_deg`` (to first order), with ``1 / view_deg^2 = 1 / l_d^2 + 1 /
l_r^2`` and ``1 / roll_deg^2 = 2 / l_r^2``. The kernel depends only on the relative rotation in C', so not on how
the object's model frame is chosen, and it is positive definite on any subset of R^9, hence a valid covariance
on SO(3).

Sampling: random Fourier features (Rahimi and Recht 2007). The spectral density of a Matern kernel of
smoothness ``nu`` in R^9 is a multivariate Student-t with ``2 nu`` degrees of freedom, so frequencies are ``w =
g sqrt(2 nu / chi2_{2 nu}) / l`` (``g`` standard normal in R^9) and the field is ``sqrt(2 / M) sum_m cos(w_m . x
+ b_m)`` with uniform phases: zero mean, variance 1, covariance the kernel (exactly in expectation over the
draw, within ~1 / sqrt(M) for one draw).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from synth.measure.profile import ViewField

# Rows of R_vo in this order: the ray (viewing direction), then the two in-plane axes.
_EMBED_ROWS = (2, 0, 1)


def matern(r: np.ndarray | float, nu: float) -> np.ndarray:
    """Matern correlation of smoothness ``nu`` at distance ``r`` (length 1, before the 1/e rescaling)."""
    from scipy.special import gamma, kv

    x = np.sqrt(2.0 * nu) * np.maximum(np.asarray(r, float), 1e-12)
    return 2.0 ** (1.0 - nu) / gamma(nu) * x**nu * kv(nu, x)


@lru_cache(maxsize=64)
def one_over_e_distance(nu: float) -> float:
    """The distance at which the Matern correlation of smoothness ``nu`` (length 1) is ``1/e``."""
    from scipy.optimize import brentq

    return float(brentq(lambda r: float(matern(r, nu)) - math.exp(-1.0), 1e-6, 50.0))


def view_kernel(r: np.ndarray | float, nu: float) -> np.ndarray:
    """The fields' correlation at scaled view distance ``r`` (``r = 1``: ``1/e``)."""
    return matern(np.asarray(r, float) * one_over_e_distance(nu), nu)


def embedding_scales(f: ViewField) -> np.ndarray:
    """Per-coordinate scale (1/rad) of the 9-D view embedding that gives ``f``'s correlation lengths."""
    view, roll = math.radians(f.view_deg), math.radians(f.roll_deg)
    inv_lr2 = 1.0 / (2.0 * roll**2)
    inv_ld2 = 1.0 / view**2 - inv_lr2  # > 0: ViewField.check asks roll_deg > view_deg / sqrt(2)
    return np.repeat([math.sqrt(inv_ld2), math.sqrt(inv_lr2), math.sqrt(inv_lr2)], 3)


class RandomViewField:
    """One draw of several independent standard-normal fields of the view, ``sum(counts)`` components in all:
    ``counts[k]`` components with the correlation lengths and smoothness of ``fields[k]``. Call with ``R_vo``
    (3x3)."""

    def __init__(self, fields: Sequence[ViewField], counts: Sequence[int], features: int,
                 rng: np.random.Generator):
        pairs = list(zip(fields, counts, strict=True))
        scales = np.concatenate([np.tile(one_over_e_distance(f.nu) * embedding_scales(f), (c, 1)) for f, c in pairs])
        nu = np.concatenate([np.full(c, f.nu) for f, c in pairs])
        n = len(scales)
        from scipy.special import gammaincinv

        g = rng.standard_normal((n, features, 9))
        # chi-square with 2 nu dof by inverting its CDF: a fixed number of draws whatever nu, so that changing one
        # field's smoothness leaves the other fields' draws as they were (and moves its own monotonically)
        chi2 = 2.0 * gammaincinv(nu[:, None, None], rng.random((n, features, 1)))
        # chi2 == 0 has probability zero; the floor only keeps a pathological draw finite
        mix = np.sqrt(2.0 * nu[:, None, None] / np.maximum(chi2, 1e-300))
        self.freq = g * mix * scales[:, None, :]
        self.phase = rng.uniform(0.0, 2.0 * math.pi, (n, features))
        self.amp = math.sqrt(2.0 / features)

    def __call__(self, R_vo: np.ndarray) -> np.ndarray:
        x = np.asarray(R_vo, float)[list(_EMBED_ROWS)].ravel()
        return self.amp * np.cos(self.freq @ x + self.phase).sum(axis=1)


def view_rotation(T_co: np.ndarray) -> np.ndarray:
    """``R_vo``: the object's orientation in frame C' (the view the estimator sees, up to distance and image
    position)."""
    from posecore.geometry import ray_frame

    T_co = np.asarray(T_co, float)
    return ray_frame(T_co[:3, 3]).T @ T_co[:3, :3]
