"""``tracker fit-covariance``: fit the paper's measurement covariance model to an estimator's errors.

Procedure (paper, "Measurement covariance estimation"): every detection is matched to the nearest GT instance of
its label in its image (translation distance below a gate); its translation error ``t_est - t_gt`` is expressed
in frame C' (camera origin, z axis along the ray to the GT object centre; x, y across it) and its rotation error
in the object frame, ``w = Log(R_gt^T R_est)`` (rad). For xy (x and y pooled), z and rotation (three components
pooled) ``sigma(n_px) = a exp(-b n_px)`` is fitted robustly:

1. start: per n_px bin (quantiles) a robust sigma 1.4826 * MAD, then weighted least squares on log sigma;
2. Gaussian maximum likelihood of ``r ~ N(0, sigma(n_px)^2)`` on the inliers ``|r| < trim * sigma(n_px)``,
   repeated until the inlier set is stable; ``a`` is corrected for the variance lost to trimming.

``n_px`` is the reader's (sidecar, else derived from the model's projection). Output: a YAML of the tracker's
covariance constants (``tracker.covariance.load_covariance_yaml``; with ``--format config`` nested under
``covariance:`` for ``tracker run --config``) and a plot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from posebop.layout import DEFAULT_FPS, DatasetLayout
from posebop.scene import read_scene_gt
from posecore.geometry import ray_frame, so3_log
from tracker.config import MATCH_GATE_M, CovarianceConfig
from tracker.covariance import save_covariance_yaml
from tracker.measurements import read_measurements


@dataclass(frozen=True)
class SigmaFit:
    """A fitted ``sigma(n) = a exp(-b n)`` (a in m or rad, b per pixel), with the number of residual components
    used (``n_inliers`` of ``n_total``) and the binned robust sigmas used to start it (for plots)."""

    a: float
    b: float
    n_inliers: int
    n_total: int
    bin_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bin_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __call__(self, n_px: np.ndarray | float) -> np.ndarray:
        return self.a * np.exp(-self.b * np.asarray(n_px, dtype=np.float64))


def _binned_mad(n: np.ndarray, r: np.ndarray, bins: int, min_per_bin: int = 20) -> tuple[np.ndarray, np.ndarray,
                                                                                           np.ndarray]:
    """(bin centre n, robust sigma, count) per n_px quantile bin; r is (N, k), components pooled per bin."""
    nb = max(1, min(bins, len(n) // min_per_bin))
    edges = np.unique(np.quantile(n, np.linspace(0, 1, nb + 1)))
    cs, ss, ws = [], [], []
    for k in range(len(edges) - 1):
        m = (n >= edges[k]) & ((n < edges[k + 1]) if k < len(edges) - 2 else (n <= edges[k + 1]))
        if m.sum() < 3:
            continue
        v = r[m].ravel()
        s = 1.4826 * np.median(np.abs(v - np.median(v)))
        if s > 0:
            cs.append(float(np.mean(n[m])))
            ss.append(float(s))
            ws.append(float(v.size))
    return np.array(cs), np.array(ss), np.array(ws)


def _trim_variance(c: float) -> float:
    """Variance of a standard normal truncated to [-c, c]."""
    phi = math.exp(-0.5 * c * c) / math.sqrt(2 * math.pi)
    return 1.0 - 2.0 * c * phi / math.erf(c / math.sqrt(2.0))


def fit_sigma(n_px: np.ndarray, residuals: np.ndarray, trim: float = 3.0, bins: int = 12,
              max_iter: int = 20) -> SigmaFit:
    """Robust fit of ``sigma(n) = a exp(-b n)`` to zero-mean residuals ``residuals`` (N,) or (N, k) (k pooled
    components sharing one sigma per row) at pixel counts ``n_px`` (N,). See the module docstring."""
    from scipy.optimize import minimize

    n = np.asarray(n_px, dtype=np.float64).reshape(-1)
    r = np.asarray(residuals, dtype=np.float64).reshape(len(n), -1)
    ok = np.isfinite(n) & np.all(np.isfinite(r), axis=1)
    n, r = n[ok], r[ok]
    if len(n) < 10:
        raise ValueError(f"need at least 10 matched measurements to fit, got {len(n)}")
    scale = max(float(np.median(n)), 1.0)  # optimise in n / scale for conditioning
    cs, ss, ws = _binned_mad(n, r, bins)
    if len(cs) >= 2:
        A = np.column_stack([np.ones_like(cs), -cs / scale])
        W = np.sqrt(ws)
        coef, *_ = np.linalg.lstsq(A * W[:, None], np.log(ss) * W, rcond=None)
        la, bs = float(coef[0]), max(float(coef[1]), 0.0)
    else:
        la, bs = math.log(1.4826 * float(np.median(np.abs(r))) + 1e-12), 0.0
    x = n / scale
    k = r.shape[1]
    inl = np.ones(r.shape, dtype=bool)
    for _ in range(max_iter):
        s = np.exp(la - bs * x)
        new = np.abs(r) < trim * s[:, None]
        if _ > 0 and np.array_equal(new, inl):
            break
        inl = new
        cnt = inl.sum(axis=1).astype(np.float64)
        sq = np.where(inl, r * r, 0.0).sum(axis=1)

        def nll(p, cnt=cnt, sq=sq):
            ls = p[0] - p[1] * x
            e = np.exp(np.clip(-2.0 * ls, -700.0, 700.0))
            f = float(np.sum(cnt * ls + 0.5 * sq * e))
            g_ls = cnt - sq * e
            return f, np.array([np.sum(g_ls), -np.sum(g_ls * x)])

        res = minimize(nll, np.array([la, bs]), jac=True, method="L-BFGS-B", bounds=[(None, None), (0.0, None)])
        la, bs = float(res.x[0]), float(res.x[1])
    a = math.exp(la) / math.sqrt(_trim_variance(trim))
    return SigmaFit(a, bs / scale, int(inl.sum()), int(r.size if k else 0), cs, ss)


@dataclass
class MatchedErrors:
    """Per matched detection: ``n_px``, translation error in C' (N,3; m), rotation error in the object frame
    (N,3; rad). ``unmatched``: detections with no GT of their label within the gate."""

    n_px: np.ndarray
    t_err: np.ndarray
    r_err: np.ndarray
    unmatched: int = 0


def matched_errors(dataset: Path, detections: Path, split: str = "test", gate_t: float = MATCH_GATE_M,
                   scene_ids: Sequence[int] | None = None, fps: float = DEFAULT_FPS) -> MatchedErrors:
    """Match every detection to the nearest same-label GT instance of its image (translation distance <
    ``gate_t`` m) and return its errors (see the module docstring)."""
    layout = DatasetLayout(Path(dataset), split)
    frames, _ = read_measurements(dataset, detections, split=split, fps=fps, scene_ids=scene_ids)
    ns, ts, rs = [], [], []
    unmatched = 0
    for sid, frs in frames.items():
        gt = read_scene_gt(layout.scene_file(sid, "scene_gt.json"))
        for fr in frs:
            insts = gt.get(fr.im_id, [])
            for d in fr.detections:
                cands = [g.T_co for g in insts if g.obj_id == d.obj_id]
                if not cands:
                    unmatched += 1
                    continue
                dist = [float(np.linalg.norm(d.T_co[:3, 3] - T[:3, 3])) for T in cands]
                j = int(np.argmin(dist))
                if dist[j] >= gate_t:
                    unmatched += 1
                    continue
                T = cands[j]
                ts.append(ray_frame(T[:3, 3]).T @ (d.T_co[:3, 3] - T[:3, 3]))
                rs.append(so3_log(T[:3, :3].T @ d.T_co[:3, :3]))
                ns.append(d.n_px)
    return MatchedErrors(np.array(ns, dtype=np.float64), np.array(ts).reshape(-1, 3), np.array(rs).reshape(-1, 3),
                         unmatched)


@dataclass(frozen=True)
class CovarianceFit:
    """The three fits (xy, z, rotation) and the tracker constants they make."""

    xy: SigmaFit
    z: SigmaFit
    rot: SigmaFit
    matched: int
    unmatched: int

    def config(self, base: CovarianceConfig | None = None) -> CovarianceConfig:
        """``CovarianceConfig`` with the fitted a, b (floors kept from ``base``, default the defaults)."""
        base = base or CovarianceConfig()
        return CovarianceConfig(self.xy.a, self.xy.b, self.z.a, self.z.b, self.rot.a, self.rot.b,
                                base.min_sigma_t, base.min_sigma_r)


def fit_errors(err: MatchedErrors, trim: float = 3.0, bins: int = 12) -> CovarianceFit:
    """Fit xy (x, y pooled), z and rotation (3 components pooled) models to matched errors."""
    return CovarianceFit(fit_sigma(err.n_px, err.t_err[:, :2], trim, bins),
                         fit_sigma(err.n_px, err.t_err[:, 2], trim, bins),
                         fit_sigma(err.n_px, err.r_err, trim, bins), len(err.n_px), err.unmatched)


def write_covariance(path: Path, fit: CovarianceFit, fmt: str = "covariance") -> None:
    """``covariance``: flat keys xy_a ... rot_b, min_sigma_t, min_sigma_r (``load_covariance_yaml``);
    ``config``: the same under ``covariance:``, a tracker config override (``tracker run --config``)."""
    path = Path(path)
    save_covariance_yaml(path, fit.config())
    if fmt == "config":
        data = yaml.safe_load(path.read_text())
        path.write_text(yaml.safe_dump({"covariance": data}, sort_keys=False))
    elif fmt != "covariance":
        raise ValueError(f"unknown format {fmt!r} (covariance or config)")


def plot_fit(path: Path, err: MatchedErrors, fit: CovarianceFit, max_points: int = 20000) -> None:
    """Scatter of |error| vs n_px with the binned robust sigmas and the fitted curves (xy, z in mm; rot in deg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(0)
    idx = np.arange(len(err.n_px))
    if len(idx) > max_points:
        idx = np.sort(rng.choice(idx, max_points, replace=False))
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    grid = np.linspace(0, max(float(err.n_px.max()), 1.0), 200)
    panels = (("xy (C')", np.abs(err.t_err[idx, :2]).ravel(), np.repeat(err.n_px[idx], 2), fit.xy, 1e3, "mm"),
              ("z (C', along the ray)", np.abs(err.t_err[idx, 2]), err.n_px[idx], fit.z, 1e3, "mm"),
              ("rotation (object frame)", np.abs(err.r_err[idx]).ravel(), np.repeat(err.n_px[idx], 3), fit.rot,
               180 / math.pi, "deg"))
    for ax, (title, r, n, f, k, unit) in zip(axes, panels, strict=True):
        ax.scatter(n, r * k, s=2, alpha=0.15, color="0.5", label="|error|")
        ax.plot(f.bin_n, f.bin_sigma * k, "o", color="tab:orange", label="binned 1.4826 MAD")
        ax.plot(grid, f(grid) * k, color="tab:blue", lw=2, label=f"a exp(-b n): a={f.a:.3g}, b={f.b:.3g}")
        ax.set_ylim(0, max(float(np.percentile(r * k, 98)), float(f(0) * k) * 1.5))
        ax.set_title(title)
        ax.set_xlabel("visible pixels n_px")
        ax.set_ylabel(f"error ({unit})")
        ax.legend(fontsize=8)
    fig.suptitle(f"covariance model fit: {fit.matched} matched detections, {fit.unmatched} unmatched")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
