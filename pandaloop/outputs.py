"""What a run writes: the time series (HDF5), the metrics (summary JSON), the figures and the video frames."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from pandaloop.loop import Record, Scenario
from pandaloop.perception import PHASES, phase_of
from posecore.geometry import invert, rotation_angle, so3_log_batch
from posecore.lazy import lazy_module

cv2 = lazy_module("cv2")  # imported on first use (its import sets LD_LIBRARY_PATH)

FORMAT_VERSION = 1
RED = (230, 40, 40)
GREEN = (40, 220, 60)


def _rms(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def _p95(x: np.ndarray) -> float:
    return float(np.percentile(x, 95)) if np.size(x) else float("nan")


def _p99(x: np.ndarray) -> float:
    return float(np.percentile(x, 99)) if np.size(x) else float("nan")


def _max(x: np.ndarray) -> float:
    return float(np.max(x)) if np.size(x) else float("nan")


SMOOTH_S = 0.01  # hand accelerations are averaged over 10 ms: the 1 kHz finite difference is mostly integration noise
UNSAFE_T = 0.05  # a reference step larger than this (m) or UNSAFE_R_DEG in one control tick counts as unsafe
UNSAFE_R_DEG = 20.0


def _runs(on: np.ndarray) -> tuple[int, int]:
    """(number of runs of True, longest run in samples) of a bool series."""
    edges = np.flatnonzero(np.diff(np.r_[0, on.astype(np.int8), 0]))
    lengths = edges[1::2] - edges[::2]
    return int(len(lengths)), int(lengths.max()) if len(lengths) else 0


def limit_metrics(tk: dict, dt: float, sustained_s: float) -> dict:
    """How often libfranka's limits engaged: time with some joint at the torque-rate limit, engagements (runs of
    ticks with some joint at it), the longest run of one joint at it, time at the torque limit and with a joint
    over its velocity limit; ``would_stop``: why a real Panda would have stopped (a velocity limit violated, the
    rate limit held ``sustained_s`` or longer: the robot no longer does what the controller asks, which a real
    controller must treat as a failure), or None."""
    rl = np.nan_to_num(tk["rate_limited"]) > 0.5
    tl = np.nan_to_num(tk["torque_limited"]) > 0.5
    vo = np.nan_to_num(tk["velocity_over"]) > 0.5
    any_rl = rl.any(axis=1) if rl.size else np.zeros(0, bool)
    engagements, _ = _runs(any_rl)
    longest = max((_runs(rl[:, j])[1] for j in range(rl.shape[1])), default=0) if rl.size else 0
    out = {"rate_limited_s": float(any_rl.sum() * dt), "rate_limit_engagements": engagements,
           "rate_limit_longest_s": longest * dt, "rate_limited_s_per_joint": (rl.sum(axis=0) * dt).tolist(),
           "torque_limited_s": float(tl.any(axis=1).sum() * dt) if tl.size else 0.0,
           "velocity_over_s": float(vo.any(axis=1).sum() * dt) if vo.size else 0.0}
    why = []
    if out["velocity_over_s"] > 0:
        k = int(np.flatnonzero(vo.any(axis=1))[0])
        why.append(f"joint velocity limit exceeded at t = {tk['t'][k]:.3f} s")
    if longest * dt >= sustained_s > 0:
        why.append(f"torque rate limited for {longest * dt:.3f} s in a row")
    out["would_stop"] = "; ".join(why) or None
    return out


def smoothness_metrics(tk: dict, dt: float) -> dict:
    """Hand linear / angular acceleration (the flange twist differenced, averaged over ``SMOOTH_S``; RMS, p99,
    max; m/s^2, rad/s^2) and the torque rate (max over joints per tick; p99, max; N m/s) of the applied command
    and of what the controller asked for before the limits."""
    acc = np.diff(tk["twist"], axis=0) / dt
    w = max(1, int(round(SMOOTH_S / dt)))
    if len(acc) >= w:
        c = np.cumsum(np.vstack([np.zeros((1, 6)), acc]), axis=0)
        acc = (c[w:] - c[:-w]) / w
    lin, ang = np.linalg.norm(acc[:, :3], axis=1), np.linalg.norm(acc[:, 3:], axis=1)
    rate = np.abs(np.diff(tk["tau"], axis=0)).max(axis=1) / dt if len(tk["tau"]) > 1 else np.zeros(0)
    req = np.abs(np.diff(tk["tau_cmd"], axis=0)).max(axis=1) / dt if len(tk["tau"]) > 1 else np.zeros(0)
    return {"hand_acc_lin_rms": _rms(lin), "hand_acc_lin_p99": _p99(lin), "hand_acc_lin_max": _max(lin),
            "hand_acc_ang_rms": _rms(ang), "hand_acc_ang_p99": _p99(ang), "hand_acc_ang_max": _max(ang),
            "torque_rate_p99": _p99(rate), "torque_rate_max": _max(rate),
            "requested_torque_rate_p99": _p99(req), "requested_torque_rate_max": _max(req)}


def metrics(rec: Record, sc: Scenario) -> dict:
    """RMS and p95 of the relative-pose error (mm, deg) per phase, smoothness (:func:`smoothness_metrics`),
    libfranka's limits (:func:`limit_metrics`), the time with no valid reference split by why (not yet
    initialised / the target not in the newest estimate: occluded or missed / estimated but not taken: the
    limiter or an unconfident track), the smallest distance to a joint limit (deg), and under ``reference`` the
    commanded object pose's own error and steppiness (:func:`reference_metrics`)."""
    tk = rec.ticks
    dt = 1.0 / sc.cfg.controller.rate_hz
    phase = np.array([phase_of(c) for c in tk["cover"]])
    out: dict = {"stopped": rec.stopped, "simulated_s": rec.sim_s, "wall_s": round(rec.wall_s, 3),
                 "real_time_factor": round(rec.sim_s / rec.wall_s, 3) if rec.wall_s > 0 else None,
                 "cpu_s": round(rec.cpu_s, 3),
                 "real_time_factor_cpu": round(rec.sim_s / rec.cpu_s, 3) if rec.cpu_s > 0 else None, "phases": {}}
    for p, name in enumerate(PHASES):
        sel = phase == p
        et, er = tk["err_t"][sel] * 1000.0, np.degrees(tk["err_r"][sel])
        out["phases"][name] = {"duration_s": float(sel.sum() * dt), "err_t_rms_mm": _rms(et), "err_t_p95_mm": _p95(et),
                               "err_r_rms_deg": _rms(er), "err_r_p95_deg": _p95(er)}
    out["reference"] = reference_metrics(rec, phase, dt)
    out |= smoothness_metrics(tk, dt)
    out["limits"] = limit_metrics(tk, dt, sc.cfg.panda.limits.sustained_rate_limit_s)
    out["torque_rate_rms"] = _rms(np.linalg.norm(np.diff(tk["tau"], axis=0) / dt, axis=1))
    out["no_valid_reference_s"] = float(np.sum(tk["ref_valid"] < 0.5) * dt)
    reason = tk["ref_reason"]
    out["no_valid_reference"] = {"not_initialised_s": float(np.sum(reason == 1) * dt),
                                 "occluded_or_missed_s": float(np.sum(reason == 2) * dt),
                                 "rejected_s": float(np.sum(reason == 3) * dt)}
    if rec.tracker.get("reference_s") is not None and len(tk["t"]):
        out["tracker_reference_us_per_tick"] = rec.tracker["reference_s"] / len(tk["t"]) * 1e6
        w = np.asarray(rec.tracker.get("sync_waits_s", []), float)
        out["tracker_waits"] = {"total_s": float(w.sum()), "median_ms": float(np.median(w) * 1e3) if w.size else
                                None, "max_ms": float(w.max() * 1e3) if w.size else None}
    from pandaloop.model import panda_arm

    arm = panda_arm()
    room = np.minimum(tk["q"] - arm.lower, arm.upper - tk["q"])
    out["min_joint_limit_margin_deg"] = float(np.degrees(room.min())) if room.size else float("nan")
    out["within_joint_limits"] = bool(room.size and room.min() > 0)
    out["estimates"] = len(rec.estimates)
    out["estimates_with_target"] = int(sum(any(d.obj_id == sc.target_id for d in e["detections"])
                                           for e in rec.estimates))
    return out


def update_ticks(rec: Record, dt: float) -> np.ndarray:
    """The ticks where an estimate reached the reference (``t_ref``: its arrival, or for the tracker the
    arrival plus the update's ``TRACKER_UPDATE_S``), sorted, within the record."""
    n = len(rec.ticks["t"])
    arr = np.array(sorted({int(round(e.get("t_ref", e["t_arrival"]) / dt)) for e in rec.estimates}), dtype=np.int64)
    return arr[(arr >= 1) & (arr < n)]


def reference_metrics(rec: Record, phase: np.ndarray, dt: float) -> dict:
    """Perception apart from control: the commanded object pose ``T_wo_ref`` against the object's true pose
    ``T_wo_gt``, per phase (RMS / p95, mm and deg), and how steppy the reference is: per update (an estimate
    reaching the reference, :func:`update_ticks`) the largest one-tick step of the reference until the next
    update (mm, deg; max, p99, RMS, and the count of unsafe ones: over ``UNSAFE_T`` or ``UNSAFE_R_DEG``), and
    the RMS of its 1 kHz second difference (translation, ``|p[k+1] - 2 p[k] + p[k-1]| / dt^2`` in m/s^2, and
    rotation, the rotation vector of ``R[k]^T R[k+1]`` differenced, rad/s^2). The ground-truth reference has
    zero error and the object's own motion as its steps."""
    tk = rec.ticks
    ref, gt = tk["T_wo_ref"], tk["T_wo_gt"]
    et = np.linalg.norm(ref[:, :3, 3] - gt[:, :3, 3], axis=1) * 1000.0
    er = np.degrees(rotation_angle(np.einsum("nji,njk->nik", ref[:, :3, :3], gt[:, :3, :3])))
    out: dict = {"phases": {}}
    for p, name in enumerate(PHASES):
        sel = phase == p
        out["phases"][name] = {"err_t_rms_mm": _rms(et[sel]), "err_t_p95_mm": _p95(et[sel]),
                               "err_r_rms_deg": _rms(er[sel]), "err_r_p95_deg": _p95(er[sel])}
    step_t = np.linalg.norm(np.diff(ref[:, :3, 3], axis=0), axis=1) * 1000.0
    jt, jr = jumps(rec, dt)
    out["updates"] = int(len(jt))
    out["jump_t_max_mm"], out["jump_t_p99_mm"], out["jump_t_rms_mm"] = _max(jt), _p99(jt), _rms(jt)
    out["jump_r_max_deg"], out["jump_r_p99_deg"], out["jump_r_rms_deg"] = _max(jr), _p99(jr), _rms(jr)
    out["unsafe_jumps"] = int(np.sum((jt > UNSAFE_T * 1000.0) | (jr > UNSAFE_R_DEG)))
    out["step_t_max_mm"] = _max(step_t)
    out["second_diff_t_rms"] = _rms(np.linalg.norm(np.diff(ref[:, :3, 3], 2, axis=0), axis=1) / dt**2)
    w = so3_log_batch(np.einsum("nji,njk->nik", ref[:-1, :3, :3], ref[1:, :3, :3]))  # rotation per tick
    out["second_diff_r_rms"] = _rms(np.linalg.norm(np.diff(w, axis=0), axis=1) / dt**2)
    return out


def jumps(rec: Record, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Per update, the largest one-tick step of the reference until the next (mm, deg): the histogram's data."""
    ref = rec.ticks["T_wo_ref"]
    n = len(ref)
    step_t = np.linalg.norm(np.diff(ref[:, :3, 3], axis=0), axis=1) * 1000.0  # [k - 1]: from tick k - 1 to k
    step_r = np.degrees(rotation_angle(np.einsum("nji,njk->nik", ref[:-1, :3, :3], ref[1:, :3, :3])))
    bounds = np.r_[update_ticks(rec, dt), n]
    pairs = [(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]
    return (np.array([step_t[a - 1:b - 1].max() for a, b in pairs]),
            np.array([step_r[a - 1:b - 1].max() for a, b in pairs]))


def write_h5(path: Path, records: dict[str, Record], sc: Scenario, config_yaml: str) -> None:
    """One group per variant: ``ticks/*`` (1 kHz), ``estimates/*`` (one row per detection), ``frames/*``."""
    import h5py

    with h5py.File(path, "w") as f:
        f.attrs["format"] = "temporal-pose robot run"
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["config_yaml"] = config_yaml
        f.attrs["target_obj_id"] = sc.target_id
        f["T_oc_desired"] = sc.T_oc_des
        f["T_fc"], f["T_fc_measured"], f["T_wb"] = sc.T_fc, sc.T_fc_measured, sc.T_wb
        for name, rec in records.items():
            g = f.create_group(name)
            g.attrs["stopped"] = rec.stopped or ""
            tg = g.create_group("ticks")
            for key, v in rec.ticks.items():
                tg.create_dataset(key, data=v, compression="gzip", compression_opts=1)
            rows = [(e["t_image"], e["t_arrival"], e["t_pose"], d.obj_id, d.score, d.n_px, d.error, d.T_co,
                     e["T_wc_measured"]) for e in rec.estimates for d in e["detections"]]
            eg = g.create_group("estimates")
            cols = ["t_image", "t_arrival", "t_pose", "obj_id", "score", "n_px", "error"]
            for i, c in enumerate(cols):
                eg[c] = np.array([r[i] for r in rows], float)
            eg["T_co"] = np.array([r[7] for r in rows], float).reshape(-1, 4, 4)
            eg["T_wc_measured"] = np.array([r[8] for r in rows], float).reshape(-1, 4, 4)
            fg = g.create_group("frames")
            for key, v in rec.frames.items():
                fg[key] = v
            if rec.tracker:
                g.attrs["tracker_stats"] = json.dumps(rec.tracker.get("stats", {}))


def _shade(ax, t: np.ndarray, cover: np.ndarray) -> None:
    phase = np.array([phase_of(c) for c in cover])
    for p, color in ((1, "#f3d9a4"), (2, "#e8a0a0")):
        on = phase == p
        edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            ax.axvspan(t[a], t[b - 1], color=color, alpha=0.6, lw=0)


LABELS = {"per_frame": "(a) per-frame", "per_frame_limited": "(a') per-frame, jump-limited",
          "tracker": "(b) tracker", "ground_truth": "(c) ground truth"}
COLORS = {"per_frame": "tab:red", "per_frame_limited": "tab:orange", "tracker": "tab:green",
          "ground_truth": "tab:gray"}


def _shaded_figure(records: dict[str, Record]):
    """Two time axes, one above the other, with the occlusion phases of the first record shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    first = next(iter(records.values()))
    for ax in axes:
        _shade(ax, first.ticks["t"], first.ticks["cover"])
    return fig, axes


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_errors(path: Path, records: dict[str, Record]) -> None:
    """Relative-pose translation and angle error over time, every variant, occlusion shaded, the instants where
    an estimate reached the tracker's reference marked (ticks at the top)."""
    fig, axes = _shaded_figure(records)
    for name, rec in records.items():
        t = rec.ticks["t"]
        axes[0].plot(t, rec.ticks["err_t"] * 1000.0, color=COLORS[name], lw=1, label=LABELS[name])
        axes[1].plot(t, np.degrees(rec.ticks["err_r"]), color=COLORS[name], lw=1)
    marked = records.get("tracker") or next(iter(records.values()))
    dt = 1.0 / 1000.0 if len(marked.ticks["t"]) < 2 else float(marked.ticks["t"][1] - marked.ticks["t"][0])
    ups = marked.ticks["t"][update_ticks(marked, dt)]
    for ax in axes:
        ax.plot(ups, np.full(len(ups), 1.0), "|", color="k", ms=6, transform=ax.get_xaxis_transform(),
                clip_on=False)
    axes[0].set_ylabel("translation error (mm)")
    axes[1].set_ylabel("angle error (deg)")
    axes[1].set_xlabel("time (s); shaded: partial (yellow) / full (red) occlusion; ticks on top: estimate updates")
    axes[0].legend(loc="upper left", fontsize=8)
    axes[0].set_title("relative pose of the hand camera to the box vs. the desired one", pad=10)
    _save(fig, path)


def plot_jumps(path: Path, records: dict[str, Record]) -> None:
    """Histograms of the reference's largest one-tick step per update (mm, deg), one line per variant, the
    unsafe thresholds marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    data = {}
    for name, rec in records.items():
        t = rec.ticks["t"]
        dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3
        data[name] = jumps(rec, dt)
    for ax, i, unit, thr in ((axes[0], 0, "mm", UNSAFE_T * 1000.0), (axes[1], 1, "deg", UNSAFE_R_DEG)):
        top = max([float(d[i].max()) for d in data.values() if d[i].size] + [thr * 1.2])
        bins = np.linspace(0.0, top, 40)
        for name, d in data.items():
            if d[i].size:
                ax.hist(d[i], bins=bins, histtype="step", color=COLORS[name], label=LABELS[name], lw=1.5)
        ax.axvline(thr, color="k", ls="--", lw=1)
        ax.set_yscale("log")
        ax.set_xlabel(f"largest reference step per update ({unit}); dashed: unsafe")
        ax.set_ylabel("updates")
    axes[0].legend(fontsize=8)
    _save(fig, path)


def plot_control(path: Path, records: dict[str, Record]) -> None:
    """Commanded torque (norm) and hand linear acceleration over time."""
    fig, axes = _shaded_figure(records)
    for name, rec in records.items():
        t = rec.ticks["t"]
        dt = t[1] - t[0] if len(t) > 1 else 1e-3
        axes[0].plot(t, np.linalg.norm(rec.ticks["tau"], axis=1), color=COLORS[name], lw=0.8, label=LABELS[name])
        acc = np.linalg.norm(np.diff(rec.ticks["twist"][:, :3], axis=0), axis=1) / dt
        axes[1].plot(t[1:], acc, color=COLORS[name], lw=0.6)
    axes[0].set_ylabel("|commanded torque| (N m)")
    axes[1].set_ylabel("hand acceleration (m/s^2)")
    axes[1].set_yscale("log")
    axes[1].set_xlabel("time (s)")
    axes[0].legend(loc="upper left", fontsize=8)
    _save(fig, path)


def _label(img: np.ndarray, text: str, org: tuple[int, int], color: tuple[int, int, int], scale: float = 0.4
           ) -> None:
    """``text`` once, in ``color``, on a dark box behind it: readable on the white sheet and the bright table
    alike (an outline drawn under antialiased text of this size doubles it)."""
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = org
    x = int(np.clip(x, 0, max(img.shape[1] - w - 4, 0)))
    y = int(np.clip(y, h + 3, img.shape[0] - base - 1))
    box = img[y - h - 3:y + base + 1, x:x + w + 4]
    box[:] = (box * 0.25).astype(np.uint8)  # darken, keep a hint of the scene
    light = tuple(min(255, c + 70) for c in color)  # a lighter tint: contrast on the dark box
    cv2.putText(img, text, (x + 2, y), cv2.FONT_HERSHEY_SIMPLEX, scale, light, 1, cv2.LINE_AA)


class FrameComposer:
    """Hand camera with the newest estimate (red) and the reference the controller is given (green: the
    tracker's prediction, or the jump-limited per-frame reference), each outline labelled, next to the external
    view, for ``poseview.video.Mp4Writer``."""

    def __init__(self, sc: Scenario, variant: str, writer) -> None:
        from poseview.overlays import draw_contour, silhouette

        self.sc, self.variant, self.writer = sc, variant, writer
        self._sil, self._draw = silhouette, draw_contour
        self.mesh = sc.models[sc.target_id]
        self.ref_name = "tracker" if variant == "tracker" else "reference"

    def __call__(self, k: int, rgb: np.ndarray, ext: np.ndarray, info: dict) -> None:
        sc = self.sc
        img = rgb.copy()
        H, W = img.shape[:2]
        T_cw = invert(info["T_wc_measured"])  # where the robot believes its camera is
        outlines = ((info["estimate"], RED, "estimate"), (info["tracker"], GREEN, self.ref_name))
        for i, (T_wo, color, name) in enumerate(outlines):
            if T_wo is None:
                continue
            mask = self._sil(self.mesh, T_cw @ T_wo, sc.K, W, H)
            self._draw(img, mask, color, 1)
            ys, xs = np.nonzero(mask)
            if len(xs):  # the label at the outline's top left (estimate) or bottom left (tracker)
                y = int(ys.min()) - 3 if i == 0 else int(ys.max()) + 12
                _label(img, name, (int(xs.min()), y), color, 0.35)
        _label(img, f"{LABELS[self.variant]}  t={info['t']:5.2f}s  {PHASES[info['phase']]}", (0, 12),
               (255, 255, 255))
        self.writer.write(np.concatenate([img, ext], axis=1))


def summary_table(summary: dict) -> str:
    """The verdict table of a run (one row per variant: safety, smoothness, Panda limits, errors, time without a
    valid reference) and the errors per phase, in markdown."""
    v = summary["variants"]
    head = ("| reference | unsafe jumps (of updates) | jump per update max / p99 (mm, deg) | hand acc p99 / max "
            "(m/s^2) | torque rate asked p99 / max (N m/s) | at rate limit (s, engagements) | a real Panda "
            "would stop | hand err visible t RMS (mm) / angle (deg) | hand err occluded t RMS (mm) | no valid "
            "reference: not init / occluded / rejected (s) | real-time factor, wall / CPU |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|\n")
    rows = []
    for name, m in v.items():
        r, lim, nv = m["reference"], m["limits"], m["no_valid_reference"]
        ph = m["phases"]
        rows.append(
            f"| {LABELS[name]} | {r['unsafe_jumps']} ({r['updates']}) | {_num(r['jump_t_max_mm'], 1)} / "
            f"{_num(r['jump_t_p99_mm'], 1)}, {_num(r['jump_r_max_deg'], 1)} / {_num(r['jump_r_p99_deg'], 1)} | "
            f"{_num(m['hand_acc_lin_p99'], 2)} / {_num(m['hand_acc_lin_max'], 2)} | "
            f"{_num(m['requested_torque_rate_p99'], 0)} / {_num(m['requested_torque_rate_max'], 0)} | "
            f"{lim['rate_limited_s']:.3f} ({lim['rate_limit_engagements']}) | {lim['would_stop'] or 'no'} | "
            f"{_num(ph['visible']['err_t_rms_mm'], 1)} / {_num(ph['visible']['err_r_rms_deg'], 2)} | "
            f"{_num(ph['occluded']['err_t_rms_mm'], 1)} | {nv['not_initialised_s']:.2f} / "
            f"{nv['occluded_or_missed_s']:.2f} / {nv['rejected_s']:.2f} | {_num(m['real_time_factor'], 2)} / "
            f"{_num(m.get('real_time_factor_cpu'), 2)} |")
    phase_head = ("\n\n| reference | phase | hand err t RMS / p95 (mm) | hand err angle RMS / p95 (deg) | "
                  "reference err t RMS / p95 (mm) | reference err angle RMS / p95 (deg) |\n|---|---|---|---|---|---|\n")
    prow = []
    for name, m in v.items():
        for p in PHASES:
            ph, rp = m["phases"][p], m["reference"]["phases"][p]
            if ph["duration_s"] <= 0:
                continue
            prow.append(f"| {LABELS[name]} | {p} ({ph['duration_s']:.1f} s) | {_num(ph['err_t_rms_mm'], 1)} / "
                        f"{_num(ph['err_t_p95_mm'], 1)} | {_num(ph['err_r_rms_deg'], 2)} / "
                        f"{_num(ph['err_r_p95_deg'], 2)} | {_num(rp['err_t_rms_mm'], 1)} / "
                        f"{_num(rp['err_t_p95_mm'], 1)} | {_num(rp['err_r_rms_deg'], 2)} / "
                        f"{_num(rp['err_r_p95_deg'], 2)} |")
    notes = ("\n\nUnsafe jump: the reference moving more than 50 mm or 20 deg in one 1 ms control tick. Hand "
             "acceleration averaged over 10 ms. Torque rate asked: what the controller commanded before "
             "libfranka's rate limiter (1000 N m/s per joint), which then held the command at the limit for the "
             "time given. Real-time factor: simulated over elapsed seconds, wall clock and the loop process's CPU "
             "(the CPU figure is what the loop needs of one core, whatever else the machine runs). Stopped runs: "
             + (summary.get("stopped") or "none") + ".\n")
    return head + "\n".join(rows) + phase_head + "\n".join(prow) + notes


def _num(v: float | None, digits: int) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f}"


def write_summary(path: Path, summary: dict) -> None:
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        return v

    path.write_text(json.dumps(clean(summary), indent=2) + "\n")
