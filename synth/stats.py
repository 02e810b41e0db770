"""``synth stats``: motion statistics of a dataset from its ``scene_extra.h5`` files, next to the numbers of the
paper's generator (docs/motion.md).

Every statistic is a finite difference between consecutive frames with the file's own time stamps
(``dt_k = t_{k+1} - t_k``), summarised as median / RMS / p90 / max, per scene and pooled over all objects and
frames of all scenes. Objects use the world poses ``T_wo``, the camera the true ``T_wc`` (not the measured one).

- linear speed ``|p_{k+1} - p_k| / dt_k`` (m/s); angular speed ``angle(R_k^T R_{k+1}) / dt_k`` (rad/s);
- linear acceleration ``|v_k - v_{k-1}| / dt`` with ``v_k = (p_{k+1} - p_k) / dt_k`` and ``dt`` the mean of
  ``dt_{k-1}`` and ``dt_k`` (= ``|p_{k+1} - 2 p_k + p_{k-1}| / dt^2`` at a constant frame rate) (m/s^2);
- angular acceleration the same with the body-frame rotation vectors ``log(R_k^T R_{k+1}) / dt_k`` (rad/s^2);
- camera viewing-direction change: the angle between the optical axes (z) of consecutive ``T_wc``, in degrees
  per frame (not divided by dt: the paper's number is per 30 fps frame).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.formats.scene_extra import read_scene_extra
from posebop.layout import DatasetLayout
from posecore.errors import ConfigError
from posecore.geometry import so3_log

# name -> (unit, label, short label of the per-scene table); the order is the order of the printed tables
STATISTICS: dict[str, tuple[str, str, str]] = {
    "object_linear_speed": ("m/s", "object linear speed", "obj v"),
    "object_angular_speed": ("rad/s", "object angular speed", "obj w"),
    "object_linear_acceleration": ("m/s^2", "object linear acceleration", "obj a"),
    "object_angular_acceleration": ("rad/s^2", "object angular acceleration", "obj dw"),
    "camera_centre_speed": ("m/s", "camera centre speed", "cam v"),
    "camera_angular_speed": ("rad/s", "camera angular speed", "cam w"),
    "camera_view_change": ("deg/frame", "camera viewing-direction change", "view deg"),
    "camera_linear_acceleration": ("m/s^2", "camera linear acceleration", "cam a"),
}
SUMMARIES = ("median", "rms", "p90", "max")

# The paper's generator, measured: the authors' trajectory sampler re-run unmodified (50 trajectories)
# and the camera paths of their published 351-frame sequences; 30 fps finite differences. The one place these
# numbers live: docs/motion.md explains them, tests and the CLI read them from here.
PAPER_REFERENCE: dict[str, dict[str, dict[str, float]]] = {
    "dynamic": {
        "object_linear_speed": {"median": 0.063, "rms": 0.149, "p90": 0.250},
        "object_angular_speed": {"median": 0.27, "rms": 0.79, "p90": 1.42},
        "object_linear_acceleration": {"median": 0.066, "rms": 0.55, "p90": 0.44},
        "camera_centre_speed": {"median": 0.17},
    },
    "static": {
        "camera_centre_speed": {"median": 0.58, "p90": 1.56},
        "camera_view_change": {"median": 2.2},
    },
}
REFERENCE_CHOICES = ("auto", "dynamic", "static", "none")

# Below these the objects count as static for the automatic reference choice (float round-off, not motion).
_STILL_SPEED = 1e-6  # m/s
_STILL_ANGULAR_SPEED = 1e-6  # rad/s


@dataclass(frozen=True)
class SceneMotion:
    """What the statistics need from one ``scene_extra.h5``: time stamps ``t`` (n,) in s, true camera poses
    ``T_wc`` (n, 4, 4) and object world poses ``T_wo`` (n, m, 4, 4), metres."""

    t: np.ndarray
    T_wc: np.ndarray
    T_wo: np.ndarray


def read_scene_motion(path: Path) -> SceneMotion:
    """Read ``timestamps``, ``T_wc`` and ``T_wo`` of a ``scene_extra.h5``.

    ConfigError when the file is missing; BopFormatError naming the file and key when a key is missing, has the
    wrong shape, or the time stamps do not increase."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: missing; 'synth stats' reads the world poses and time stamps of each scene "
                          "from it (written by 'synth generate')")
    extra = read_scene_extra(path)
    t, T_wc, T_wo = extra.timestamps, extra.T_wc, extra.T_wo
    n = len(t)
    if n > 1 and not np.all(np.diff(t) > 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise BopFormatError(f"{path}: timestamps: not increasing at frame {k + 1} ({t[k]} -> {t[k + 1]})")
    return SceneMotion(t, T_wc, T_wo)


# --- finite differences: pure functions on (n, ...) sequences -------------------------------------------------

def _per_step(x: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """``x`` (n-1, ...) divided by the step ``dt`` (n-1,), broadcast over the trailing axes."""
    return x / dt.reshape(-1, *([1] * (x.ndim - 1)))


def _second_difference(rate: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Norm of the change of a per-step rate (n-1, ..., 3) over the mean of the two steps: (n-2, ...)."""
    mid = 0.5 * (dt[1:] + dt[:-1])
    return np.linalg.norm(_per_step(np.diff(rate, axis=0), mid), axis=-1)


def pose_rates(T: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]:
    """Finite-difference rates of a pose sequence ``T`` (n, ..., 4, 4) at times ``t`` (n,): ``linear_speed``,
    ``angular_speed`` (n-1, ...), ``linear_acceleration``, ``angular_acceleration`` (n-2, ...); SI units,
    angular quantities from the body-frame rotation vectors ``log(R_k^T R_{k+1})``."""
    dt = np.diff(t)
    if len(t) < 2:
        empty = np.zeros((0, *T.shape[1:-2]))
        return {"linear_speed": empty, "angular_speed": empty, "linear_acceleration": empty,
                "angular_acceleration": empty}
    velocity = _per_step(np.diff(T[..., :3, 3], axis=0), dt)
    R = T[..., :3, :3]
    R_step = np.einsum("...ji,...jk->...ik", R[:-1], R[1:])  # R_k^T R_{k+1}
    omega = _per_step(so3_log(R_step), dt)
    return {"linear_speed": np.linalg.norm(velocity, axis=-1), "angular_speed": np.linalg.norm(omega, axis=-1),
            "linear_acceleration": _second_difference(velocity, dt),
            "angular_acceleration": _second_difference(omega, dt)}


def view_direction_change_deg(T_wc: np.ndarray) -> np.ndarray:
    """Angle (deg) between the optical axes (z) of consecutive camera poses ``T_wc`` (n, 4, 4): (n-1,)."""
    z = T_wc[:, :3, 2]
    a, b = z[:-1], z[1:]
    # atan2 of |a x b| and a.b stays accurate for the sub-degree angles of a smooth path
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("ij,ij->i", a, b)))


def scene_samples(motion: SceneMotion) -> dict[str, np.ndarray]:
    """Every sample of every statistic of one scene, flattened over objects and frames (keys: STATISTICS)."""
    obj = pose_rates(motion.T_wo, motion.t)
    cam = pose_rates(motion.T_wc, motion.t)
    return {
        "object_linear_speed": obj["linear_speed"].ravel(),
        "object_angular_speed": obj["angular_speed"].ravel(),
        "object_linear_acceleration": obj["linear_acceleration"].ravel(),
        "object_angular_acceleration": obj["angular_acceleration"].ravel(),
        "camera_centre_speed": cam["linear_speed"],
        "camera_angular_speed": cam["angular_speed"],
        "camera_view_change": view_direction_change_deg(motion.T_wc),
        "camera_linear_acceleration": cam["linear_acceleration"],
    }


def summarise(values: np.ndarray) -> dict[str, float | int | None]:
    """``n``, median, RMS, p90 (linear interpolation) and max of ``values``; None for each with no sample."""
    values = np.asarray(values, dtype=np.float64).ravel()
    if values.size == 0:
        return {"n": 0, **{s: None for s in SUMMARIES}}
    return {"n": int(values.size), "median": float(np.median(values)), "rms": float(np.sqrt(np.mean(values**2))),
            "p90": float(np.percentile(values, 90)), "max": float(values.max())}


def _summaries(samples: dict[str, np.ndarray]) -> dict[str, dict]:
    return {name: summarise(samples[name]) for name in STATISTICS}


def ratios(ours: dict[str, dict], reference: dict[str, dict[str, float]]) -> dict[str, dict[str, float | None]]:
    """ours / paper for every reference number (None where ours has no sample)."""
    out: dict[str, dict[str, float | None]] = {}
    for name, ref in reference.items():
        out[name] = {s: (None if ours[name][s] is None else ours[name][s] / value) for s, value in ref.items()}
    return out


def motion_stats(dataset: Path, split: str = "test", scenes: Sequence[int] | None = None,
                 reference: str = "auto") -> dict:
    """Motion statistics of ``dataset`` (all scenes of ``split``, or ``scenes``) as plain JSON-ready data:
    ``pooled`` and ``per_scene`` (scene id as a string) summaries of every statistic in STATISTICS, the chosen
    paper ``reference`` set (``auto``: ``dynamic`` when the objects move, ``static`` when they do not; ``none``)
    and ``ratio`` ours / paper where a reference number exists.

    ConfigError for a folder that is not a dataset, a missing scene or scene_extra.h5, or an unknown reference;
    BopFormatError for a malformed scene_extra.h5."""
    if reference not in REFERENCE_CHOICES:
        raise ConfigError(f"reference: '{reference}' is not one of {', '.join(REFERENCE_CHOICES)}")
    dataset = Path(dataset)
    layout = DatasetLayout(dataset, split)
    if not layout.camera_json.is_file():
        raise ConfigError(f"{dataset}: not a BOP dataset (no camera.json)")
    all_ids = layout.scene_ids()
    if not all_ids:
        raise ConfigError(f"{layout.split_dir}: no scenes in split '{split}'")
    ids = sorted(all_ids if scenes is None else set(scenes))
    missing = sorted(set(ids) - set(all_ids))
    if missing:
        raise ConfigError(f"{layout.split_dir}: no scene(s) {missing} (has {all_ids})")
    motions = {sid: read_scene_motion(layout.scene_h5(sid)) for sid in ids}  # all read before any work
    per_scene_samples = {sid: scene_samples(m) for sid, m in motions.items()}
    pooled = _summaries({name: np.concatenate([s[name] for s in per_scene_samples.values()])
                         for name in STATISTICS})
    if reference == "auto":
        moving = any((pooled[name]["max"] or 0.0) > still for name, still in
                     (("object_linear_speed", _STILL_SPEED), ("object_angular_speed", _STILL_ANGULAR_SPEED)))
        reference = "dynamic" if moving else "static"
    ref = {} if reference == "none" else PAPER_REFERENCE[reference]
    return {
        "dataset": str(dataset),
        "split": split,
        "scenes": ids,
        "frames": int(sum(len(m.t) for m in motions.values())),
        "objects": int(sum(m.T_wo.shape[1] for m in motions.values())),
        "units": {name: unit for name, (unit, _, _) in STATISTICS.items()},
        "reference_set": None if reference == "none" else reference,
        "pooled": pooled,
        "per_scene": {str(sid): _summaries(s) for sid, s in per_scene_samples.items()},
        "reference": ref,
        "ratio": ratios(pooled, ref),
    }


# --- text ----------------------------------------------------------------------------------------------------

def _num(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.2e}"


def format_stats(stats: dict) -> str:
    """The readable table of ``motion_stats``: pooled with the paper's numbers and ratios, then per scene."""
    ref, ratio = stats["reference"], stats["ratio"]
    compared = ("no reference" if stats["reference_set"] is None else
                f"paper = the paper's generator ({stats['reference_set']}, 30 fps), ratio = ours / paper")
    lines = [f"{stats['dataset']} ({stats['split']}): {len(stats['scenes'])} scene(s), {stats['frames']} frames, "
             f"{stats['objects']} object tracks; finite differences between consecutive frames",
             f"pooled; {compared}",
             f"{'statistic':<32} {'unit':<10} {'n':>7} {'median':>8} {'rms':>8} {'p90':>8} {'max':>8}   "
             f"{'paper median/rms/p90':<22} ratio"]
    for name, (unit, label, _) in STATISTICS.items():
        s = stats["pooled"][name]
        row = f"{label:<32} {unit:<10} {s['n']:>7} " + " ".join(f"{_num(s[k]):>8}" for k in SUMMARIES)
        if name in ref:
            paper = " / ".join(_num(ref[name].get(k)) for k in ("median", "rms", "p90"))
            rel = " / ".join(_num(ratio[name].get(k)) for k in ("median", "rms", "p90"))
            row += f"   {paper:<22} {rel}"
        lines.append(row)
    lines += ["", "per scene, median (p90); units as above",
              f"{'scene':>6} " + " ".join(f"{short:>16}" for _, _, short in STATISTICS.values())]
    for sid, per in stats["per_scene"].items():
        cells = [f"{_num(per[n]['median'])} ({_num(per[n]['p90'])})" for n in STATISTICS]
        lines.append(f"{sid:>6} " + " ".join(f"{c:>16}" for c in cells))
    return "\n".join(lines)


def write_stats_json(path: Path, stats: dict) -> None:
    """Write ``motion_stats``' result atomically (temporary file, then rename)."""
    from posebop.jsonio import write_json

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, stats)
