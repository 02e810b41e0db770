"""The pose-error metrics, one entry each in :data:`METRICS` (a new metric: one class here and one line there).

The headline AR (the mean over metrics) is over the metrics a run asks for (``--metrics``,
``EvalSettings.metrics``); by default the metrics marked ``headline``, BOP19's VSD, MSSD and MSPD, so a metric
added to the registry is computed and joins AR only when asked for.

A metric gives its thresholds (the correctness thresholds recall and precision average over), whether it needs
the scene depth (and a depth renderer), and the errors of one estimate against the valid GT instances of its
(image, object), computed as bop_toolkit does (millimetres, its shortcuts). The per-image state it reads (scene
depth, GT renders, K) is :class:`poseeval.scoring.ImageEval`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np

from poseeval import errors as E

if TYPE_CHECKING:
    from poseeval.dataset import EvalModel
    from poseeval.scoring import ImageEval


def mm(T: np.ndarray) -> np.ndarray:
    """4x4 pose with its translation in millimetres."""
    T = np.array(T, dtype=np.float64)
    T[:3, 3] *= 1000.0
    return T


class Metric:
    """One pose-error metric. ``name``: the key in settings, JSON and ``--metrics``; ``label``: in tables."""

    name: ClassVar[str]
    label: ClassVar[str]
    needs_depth: ClassVar[bool] = False
    headline: ClassVar[bool] = False  # evaluated (and in AR) by default; otherwise only when asked for

    def thresholds(self) -> tuple[np.ndarray, np.ndarray | None]:
        """``(thresholds (n_c,), index of the error column per threshold or None)``: an estimate is correct at
        threshold c when its error (column ``index[c]`` of :meth:`errors`) is below ``thresholds[c]``."""
        raise NotImplementedError

    def errors(self, img: ImageEval, obj_id: int, model: EvalModel, T_gts_mm: list[np.ndarray],
               valid_ids: list[int], T_co: np.ndarray) -> np.ndarray:
        """Errors of the estimate ``T_co`` (m) against each valid GT (``T_gts_mm``, GT ids ``valid_ids``):
        (n_gt,) or (n_gt, n_columns)."""
        raise NotImplementedError


class VSD(Metric):
    """Visible surface discrepancy (delta 15 mm, tau 0.05..0.5 x diameter, thresholds 0.05..0.5: 100
    combinations, tau-major); error 1 when the projected bounding spheres do not overlap."""

    name, label, needs_depth, headline = "vsd", "VSD", True, True

    def thresholds(self):
        n_t, n_th = len(E.VSD_TAUS), len(E.VSD_THRESHOLDS)
        return np.tile(E.VSD_THRESHOLDS, n_t), np.repeat(np.arange(n_t), n_th)

    def errors(self, img, obj_id, model, T_gts_mm, valid_ids, T_co):
        diam = model.diameter_mm
        K = img.K
        Te = mm(T_co)
        row = np.ones((len(T_gts_mm), len(E.VSD_TAUS)))
        est_render = None
        for b, (g, Tg) in enumerate(zip(valid_ids, T_gts_mm, strict=True)):
            if not E.overlapping_sphere_projections(0.5 * diam, Te[:3, 3], Tg[:3, 3]):
                continue
            rg = img.gt_distance(g)
            if est_render is None:
                est_render = (_distance_crop(img.ren.render_cropped(obj_id, T_co, K), K),)
            re_ = est_render[0]
            if re_ is None and rg is None:
                continue  # union empty: error 1
            win = _union([r[1] for r in (re_, rg) if r is not None])
            row[b] = E.vsd_from_distances(_paste(win, re_, win), _paste(win, rg, win), img.test_distance(win),
                                          img.settings.vsd_delta_mm, E.VSD_TAUS, diam)
        return row


class MSSD(Metric):
    """Maximum symmetry-aware surface distance / diameter (thresholds 0.05..0.5); inf when the centres are a
    diameter or more apart."""

    name, label, headline = "mssd", "MSSD", True

    def thresholds(self):
        return E.MSSD_THRESHOLDS.copy(), None

    def errors(self, img, obj_id, model, T_gts_mm, valid_ids, T_co):
        th, _ = img.ths[self.name]
        diam = model.diameter_mm
        Te = mm(T_co)
        row = np.full(len(T_gts_mm), np.inf)
        cap = float(th.max()) * diam * (1 + 1e-9)
        for b, Tg in enumerate(T_gts_mm):
            if np.linalg.norm(Te[:3, 3] - Tg[:3, 3]) < diam:
                row[b] = E.mssd(Te, Tg, model.hull_mm, model.syms_mm, cap) / diam
        return row


class MSPD(Metric):
    """Maximum symmetry-aware projection distance (px, thresholds 5..50 x width / 640)."""

    name, label, headline = "mspd", "MSPD", True

    def thresholds(self):
        return E.MSPD_THRESHOLDS.copy(), None

    def errors(self, img, obj_id, model, T_gts_mm, valid_ids, T_co):
        th, _ = img.ths[self.name]
        Te = mm(T_co)
        cap = float(th.max()) / img.mspd_scale * (1 + 1e-9)
        return np.array([img.mspd_scale * E.mspd(Te, Tg, img.K, model.pts_mm, model.syms_mm, cap)
                         for Tg in T_gts_mm])


METRICS: dict[str, Metric] = {m.name: m for m in (VSD(), MSSD(), MSPD())}


def headline_metrics() -> tuple[str, ...]:
    """The metrics evaluated, and averaged into AR, when a run names none: the registered ``headline`` ones."""
    return tuple(name for name, m in METRICS.items() if m.headline)


def metric(name: str) -> Metric:
    """The registered metric ``name``; ValueError naming the choices otherwise."""
    try:
        return METRICS[name]
    except KeyError:
        raise ValueError(f"unknown metric '{name}' (choose from {', '.join(METRICS)})") from None


def _distance_crop(crop, K: np.ndarray):
    """A render's ``(depth crop in m, window)`` as ``(distance along the ray in mm, window)``, or None: the same
    values, pixel for pixel, as converting the crop pasted into any larger window."""
    if crop is None:
        return None
    d, win = crop
    return E.depth_to_distance(d * 1000.0, K, (win[0], win[1])), win


def _paste(win, crop, union) -> np.ndarray:
    u0, v0, w, h = union
    out = np.zeros((h, w))
    if crop is not None:
        d, (a, b, cw, ch) = crop
        out[b - v0:b - v0 + ch, a - u0:a - u0 + cw] = d
    return out


def _union(wins):
    u0 = min(w[0] for w in wins)
    v0 = min(w[1] for w in wins)
    u1 = max(w[0] + w[2] for w in wins)
    v1 = max(w[1] + w[3] for w in wins)
    return (u0, v0, u1 - u0, v1 - v0)
