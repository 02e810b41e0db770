"""What a run writes: the time series (HDF5), the metrics (summary JSON), the figures and the video frames."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

from posebop.geometry import invert, rotation_angle, so3_log_batch
from robot.loop import Record, Scenario
from robot.perception import PHASES, phase_of

FORMAT_VERSION = 1
RED = (230, 40, 40)
GREEN = (40, 220, 60)


def _rms(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def _p95(x: np.ndarray) -> float:
    return float(np.percentile(x, 95)) if np.size(x) else float("nan")


def metrics(rec: Record, sc: Scenario) -> dict:
    """RMS and p95 of the relative-pose error (mm, deg) per phase, the hand's linear / angular acceleration
    RMS (m/s^2, rad/s^2, finite differences of the 1 kHz flange twist), the torque-rate RMS (N m/s, norm over
    the joints), the time with no valid reference, the smallest distance to a joint limit (deg), and under
    ``reference`` the commanded object pose's own error and steppiness (:func:`reference_metrics`)."""
    tk = rec.ticks
    dt = 1.0 / sc.cfg.controller.rate_hz
    phase = np.array([phase_of(c) for c in tk["cover"]])
    out: dict = {"stopped": rec.stopped, "simulated_s": rec.sim_s, "wall_s": round(rec.wall_s, 3),
                 "real_time_factor": round(rec.sim_s / rec.wall_s, 3) if rec.wall_s > 0 else None, "phases": {}}
    for p, name in enumerate(PHASES):
        sel = phase == p
        et, er = tk["err_t"][sel] * 1000.0, np.degrees(tk["err_r"][sel])
        out["phases"][name] = {"duration_s": float(sel.sum() * dt), "err_t_rms_mm": _rms(et), "err_t_p95_mm": _p95(et),
                               "err_r_rms_deg": _rms(er), "err_r_p95_deg": _p95(er)}
    out["reference"] = reference_metrics(rec, phase, dt)
    acc = np.diff(tk["twist"], axis=0) / dt
    out["hand_acc_lin_rms"] = _rms(np.linalg.norm(acc[:, :3], axis=1))
    out["hand_acc_ang_rms"] = _rms(np.linalg.norm(acc[:, 3:], axis=1))
    out["torque_rate_rms"] = _rms(np.linalg.norm(np.diff(tk["tau"], axis=0) / dt, axis=1))
    out["no_valid_reference_s"] = float(np.sum(tk["ref_valid"] < 0.5) * dt)
    from robot.model import panda_arm

    arm = panda_arm()
    room = np.minimum(tk["q"] - arm.lower, arm.upper - tk["q"])
    out["min_joint_limit_margin_deg"] = float(np.degrees(room.min())) if room.size else float("nan")
    out["within_joint_limits"] = bool(room.size and room.min() > 0)
    out["estimates"] = len(rec.estimates)
    out["estimates_with_target"] = int(sum(any(d.obj_id == sc.target_id for d in e["detections"])
                                           for e in rec.estimates))
    return out


def reference_metrics(rec: Record, phase: np.ndarray, dt: float) -> dict:
    """Perception apart from control: the commanded object pose ``T_wo_ref`` against the object's true pose
    ``T_wo_gt``, per phase (RMS / p95, mm and deg), and how steppy the reference is: the RMS of its jump at the
    ticks where an estimate reached it (``t_ref``: its arrival, or for the tracker the arrival plus the update's
    ``TRACKER_UPDATE_S``; mm, deg) and the RMS of its 1 kHz second difference (translation,
    ``|p[k+1] - 2 p[k] + p[k-1]| / dt^2`` in m/s^2, and rotation, the rotation vector of ``R[k]^T R[k+1]``
    differenced, rad/s^2). The ground-truth reference has zero error and the object's own acceleration as its second
    difference."""
    tk = rec.ticks
    ref, gt = tk["T_wo_ref"], tk["T_wo_gt"]
    et = np.linalg.norm(ref[:, :3, 3] - gt[:, :3, 3], axis=1) * 1000.0
    er = np.degrees(rotation_angle(np.einsum("nji,njk->nik", ref[:, :3, :3], gt[:, :3, :3])))
    out: dict = {"phases": {}}
    for p, name in enumerate(PHASES):
        sel = phase == p
        out["phases"][name] = {"err_t_rms_mm": _rms(et[sel]), "err_t_p95_mm": _p95(et[sel]),
                               "err_r_rms_deg": _rms(er[sel]), "err_r_p95_deg": _p95(er[sel])}
    n = len(ref)
    step_t = np.linalg.norm(np.diff(ref[:, :3, 3], axis=0), axis=1)  # step_t[k - 1]: from tick k - 1 to k
    step_r = rotation_angle(np.einsum("nji,njk->nik", ref[:-1, :3, :3], ref[1:, :3, :3]))
    arr = np.array(sorted({int(round(e.get("t_ref", e["t_arrival"]) / dt)) for e in rec.estimates}), dtype=np.int64)
    arr = arr[(arr >= 1) & (arr < n)]
    out["jump_at_arrival_t_rms_mm"] = _rms(step_t[arr - 1] * 1000.0)
    out["jump_at_arrival_r_rms_deg"] = _rms(np.degrees(step_r[arr - 1]))
    out["second_diff_t_rms"] = _rms(np.linalg.norm(np.diff(ref[:, :3, 3], 2, axis=0), axis=1) / dt**2)
    w = so3_log_batch(np.einsum("nji,njk->nik", ref[:-1, :3, :3], ref[1:, :3, :3]))  # rotation per tick
    out["second_diff_r_rms"] = _rms(np.linalg.norm(np.diff(w, axis=0), axis=1) / dt**2)
    return out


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


LABELS = {"per_frame": "(a) per-frame", "tracker": "(b) tracker", "ground_truth": "(c) ground truth"}
COLORS = {"per_frame": "tab:red", "tracker": "tab:green", "ground_truth": "tab:gray"}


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
    """Relative-pose translation and angle error over time, the three variants, occlusion shaded."""
    fig, axes = _shaded_figure(records)
    for name, rec in records.items():
        t = rec.ticks["t"]
        axes[0].plot(t, rec.ticks["err_t"] * 1000.0, color=COLORS[name], lw=1, label=LABELS[name])
        axes[1].plot(t, np.degrees(rec.ticks["err_r"]), color=COLORS[name], lw=1)
    axes[0].set_ylabel("translation error (mm)")
    axes[1].set_ylabel("angle error (deg)")
    axes[1].set_xlabel("time (s); shaded: partial (yellow) / full (red) occlusion")
    axes[0].legend(loc="upper left", fontsize=8)
    axes[0].set_title("relative pose of the hand camera to the box vs. the desired one")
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


class FrameComposer:
    """Hand camera with the newest estimate (red) and the tracker's prediction (green) drawn on it, next to
    the external view, for ``posebop.video.Mp4Writer``."""

    def __init__(self, sc: Scenario, variant: str, writer) -> None:
        from tracker.viz import draw_contour, silhouette

        self.sc, self.variant, self.writer = sc, variant, writer
        self._sil, self._draw = silhouette, draw_contour
        self.mesh = sc.models[sc.target_id]

    def __call__(self, k: int, rgb: np.ndarray, ext: np.ndarray, info: dict) -> None:
        sc = self.sc
        img = rgb.copy()
        H, W = img.shape[:2]
        T_cw = invert(info["T_wc_measured"])  # where the robot believes its camera is
        for T_wo, color in ((info["estimate"], RED), (info["tracker"], GREEN)):
            if T_wo is not None:
                self._draw(img, self._sil(self.mesh, T_cw @ T_wo, sc.K, W, H), color, 1)
        text = f"{LABELS[self.variant]}  t={info['t']:5.2f}s  {PHASES[info['phase']]}"
        for color, width in (((0, 0, 0), 3), ((255, 255, 255), 1)):  # outlined: readable on the white sheet too
            cv2.putText(img, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, color, width, cv2.LINE_AA)
        self.writer.write(np.concatenate([img, ext], axis=1))


def summary_table(summary: dict) -> str:
    """The markdown table of a run's summary (results/robot.md)."""
    head = ("| reference | phase | err t RMS / p95 (mm) | err angle RMS / p95 (deg) |\n"
            "|---|---|---|---|\n")
    rows = []
    for name, m in summary["variants"].items():
        for p in PHASES:
            ph = m["phases"][p]
            if ph["duration_s"] <= 0:
                continue
            rows.append(f"| {LABELS[name]} | {p} ({ph['duration_s']:.1f} s) | {ph['err_t_rms_mm']:.1f} / "
                        f"{ph['err_t_p95_mm']:.1f} | {ph['err_r_rms_deg']:.2f} / {ph['err_r_p95_deg']:.2f} |")
    ctrl = ("\n\n| reference | hand acc. RMS lin (m/s^2) / ang (rad/s^2) | torque rate RMS (N m/s) | no valid "
            "reference (s) | joint limits kept (min margin, deg) | real-time factor | stopped |\n"
            "|---|---|---|---|---|---|---|\n")
    crow = []
    for name, m in summary["variants"].items():
        crow.append(f"| {LABELS[name]} | {m['hand_acc_lin_rms']:.3f} / {m['hand_acc_ang_rms']:.3f} | "
                    f"{m['torque_rate_rms']:.1f} | {m['no_valid_reference_s']:.2f} | "
                    f"{'yes' if m['within_joint_limits'] else 'no'} ({m['min_joint_limit_margin_deg']:.1f}) | "
                    f"{m['real_time_factor']:.2f} | {m['stopped'] or 'no'} |")
    ref = ("\n\n| reference | reference error t RMS vis / partial / occl (mm) | angle RMS vis / partial / occl (deg) | "
           "jump at arrival RMS (mm / deg) | 2nd difference RMS (m/s^2 / rad/s^2) |\n|---|---|---|---|---|\n")
    rrow = []
    for name, m in summary["variants"].items():
        r = m["reference"]
        et = " / ".join(_num(r["phases"][p]["err_t_rms_mm"], 1) for p in PHASES)
        er = " / ".join(_num(r["phases"][p]["err_r_rms_deg"], 2) for p in PHASES)
        rrow.append(f"| {LABELS[name]} | {et} | {er} | {_num(r['jump_at_arrival_t_rms_mm'], 2)} / "
                    f"{_num(r['jump_at_arrival_r_rms_deg'], 2)} | {_num(r['second_diff_t_rms'], 1)} / "
                    f"{_num(r['second_diff_r_rms'], 1)} |")
    return head + "\n".join(rows) + ctrl + "\n".join(crow) + ref + "\n".join(rrow) + "\n"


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
