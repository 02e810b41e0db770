"""``python -m research.error_averaging``: how much of a per-frame estimator's error any tracker could average
away over a window of frames, given a perfect motion model (no lag).

For each object track of the estimates (``synth measure-report``'s matching: each estimate against the GT pose of
the instance it lies nearest, gross errors > 100 mm / 30 deg left out), the errors of the non-gross estimates in
the last ``W`` frames (the window an online smoother holds) are averaged, in the camera frame: translation x, y,
z (mm) and the rotation vector (deg). The RMS of the averaged error against the RMS of one frame's says what
averaging can buy; ``(RMS 1 / RMS W)^2`` is the number of independent samples the window holds. White errors give
``W``; errors that stay correlated over the window give ~1. The view change per frame (the GT direction from
the object to the camera, in the object's frame) is what the errors follow.

    .venv/bin/python -m research.error_averaging DATASET ESTIMATES.csv --scenes 3-9 [--windows 1 5 10 30 0]
    .venv/bin/python -m research.error_averaging DATASET ESTIMATES.csv --scenes 3-9 --figure OUT.png
    .venv/bin/python -m research.error_averaging DATASET ESTIMATES.csv --shuffle-out OUT/NAME.csv
    .venv/bin/python -m research.error_averaging DATASET ESTIMATES.csv --scenes 3-9 --track WORK \
        [--preset const-velocity-recall] [--motion-noise 0.01:0.1 0.1:1 1:2]

``0`` in ``--windows``: the whole track (what a constant-pose model averages on a static object).

``--figure``: the independent samples against the window (1-60 frames), per axis, for the estimates as they are
and shuffled in time (below).

``--shuffle-out``: the same estimates with the correlation over time taken out, to run a tracker on. Each
correct estimate of ``synth measure`` (its sidecar's ``sim`` record: error ``ok``) is given the error, in the camera
frame, of another correct estimate of the same instance in the same scene (a random permutation per instance,
seeded); every other row (gross errors, wrong labels, spurious ones), the row order, scores and the sidecar stay
as they are. Each instance keeps its errors' distribution; only their order in time changes.

``--track WORK``: the tracker (``--preset``, at each ``--motion-noise`` level ``accel_noise_t:accel_noise_r``; a
constant-pose preset as it is) on
the estimates as they are and shuffled, and the accuracy of its matched outputs against the per-frame ones
(``research.front_diagnostics credit``: mean MSSD / MSPD credit of the outputs matched at a threshold). What the
shuffle changes is what the errors' correlation over time costs the tracker.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from posecore.cli import ArgumentParser, add_common_options, add_scenes_option, check_output_path, run_cli

AXES = ("x", "y", "z", "rot")


def window_average(frames: np.ndarray, errors: np.ndarray, window: int) -> np.ndarray:
    """Mean of the rows of ``errors`` (m, k) whose frame lies in ``(frame - window, frame]``, for each row
    (``frames`` ascending; ``window`` 0: every row of the track)."""
    if window <= 0:
        return np.broadcast_to(errors.mean(axis=0), errors.shape).copy()
    csum = np.vstack([np.zeros((1, errors.shape[1])), np.cumsum(errors, axis=0)])
    lo = np.searchsorted(frames, frames - window, side="right")
    hi = np.arange(1, len(frames) + 1)
    return (csum[hi] - csum[lo]) / (hi - lo)[:, None]


def _rms(errors: np.ndarray) -> list[float]:
    """RMS of x, y, z (per component) and of the rotation vector's norm."""
    t = np.sqrt(np.mean(errors[:, :3] ** 2, axis=0))
    r = np.sqrt(np.mean(np.sum(errors[:, 3:] ** 2, axis=1)))
    return [float(v) for v in t] + [float(r)]


def averaging_table(tracks: Sequence, windows: Sequence[int]) -> dict:
    """Per window: RMS per axis of the window-averaged errors (mm, deg) and the independent samples it holds;
    plus the median view change per frame (deg) and the samples used."""
    windows = [1] + [w for w in windows if w != 1]  # one frame: what the others are compared with
    per_window: dict[int, list[np.ndarray]] = {w: [] for w in windows}
    view_steps: list[np.ndarray] = []
    for tr in tracks:
        keep = ~tr.gross
        if keep.sum() < 2:
            continue
        frames = tr.frame[keep]
        E = np.column_stack([tr.t_err[keep], np.degrees(tr.rotvec[keep])])
        for w in windows:
            per_window[w].append(window_average(frames, E, w))
        consecutive = np.diff(tr.frame) == 1
        cosang = np.clip(np.sum(tr.view[1:] * tr.view[:-1], axis=1), -1.0, 1.0)
        view_steps.append(np.degrees(np.arccos(cosang))[consecutive])
    if not per_window[1]:
        from posecore.errors import UserError

        raise UserError("no object track with two or more non-gross estimates: nothing to average")
    rms = {w: _rms(np.vstack(per_window[w])) for w in windows}
    single = rms[1]
    steps = np.concatenate(view_steps) if view_steps else np.zeros(0)
    return {
        "samples": int(sum(len(a) for a in per_window[1])),
        "view_change_per_frame_deg": float(np.median(steps)) if steps.size else None,
        "windows": {str(w): {"rms": dict(zip(AXES, r, strict=True)),
                             "independent_samples": dict(zip(AXES, [(s / v) ** 2 if v > 0 else None
                                                                    for s, v in zip(single, r, strict=True)],
                                                             strict=True))}
                    for w, r in rms.items()},
    }


def format_table(name: str, table: dict) -> str:
    rows = [f"{name}: {table['samples']} non-gross estimates, view change per frame (median) "
            f"{table['view_change_per_frame_deg']:.2f} deg",
            "| window (frames) | RMS x / y / z (mm), rotation (deg) | independent samples x / y / z / rotation |",
            "|---|---|---|"]
    for w, row in table["windows"].items():
        r, n = row["rms"], row["independent_samples"]
        rows.append(f"| {'whole track' if w == '0' else w} | {r['x']:.2f} / {r['y']:.2f} / {r['z']:.2f}, "
                    f"{r['rot']:.2f} | {' / '.join(f'{n[a]:.1f}' for a in AXES)} |")
    return "\n".join(rows)


def shuffle_in_time(dataset: Path, csv: Path, out: Path, seed: int = 0) -> int:
    """Write ``csv``'s estimates with each instance's correct errors permuted over its frames (module docstring)
    to ``out`` with its sidecar; the number of rows changed."""
    import dataclasses

    from posebop.formats.sidecar import read_sidecar, sidecar_path, write_sidecar
    from posebop.layout import DatasetLayout
    from posebop.results import Estimate, read_results, write_results
    from posebop.scene import read_scene_gt
    from posecore.errors import UserError

    rows, _ = read_results(csv)
    side = read_sidecar(sidecar_path(csv), len(rows))
    if not side.sim or "gt_id" not in side.sim or "error" not in side.sim:
        raise UserError(f"{sidecar_path(csv)}: no simulator record (sim.gt_id, sim.error): estimates of "
                        "'synth measure' only")
    layout = DatasetLayout(Path(dataset))
    gt_id, kind = side.sim["gt_id"], side.sim["error"]
    per_instance: dict[tuple[int, int], list[int]] = {}
    for i, e in enumerate(rows):
        if kind[i] == "ok" and gt_id[i] >= 0:
            per_instance.setdefault((e.scene_id, int(gt_id[i])), []).append(i)
    gts = {sid: read_scene_gt(layout.scene_file(sid, "scene_gt.json")) for sid in sorted({k[0] for k in per_instance})}
    new = list(rows)
    for (sid, g), idx in sorted(per_instance.items()):
        T_gt = np.array([gts[sid][rows[i].im_id][g].T_co for i in idx])
        T_est = np.array([rows[i].T_co for i in idx])
        t_err = T_est[:, :3, 3] - T_gt[:, :3, 3]
        R_err = np.einsum("nij,nkj->nik", T_est[:, :3, :3], T_gt[:, :3, :3])  # R_est R_gt^T
        perm = np.random.default_rng([seed, sid, g]).permutation(len(idx))
        for k, i in enumerate(idx):
            T = np.eye(4)
            T[:3, :3] = R_err[perm[k]] @ T_gt[k, :3, :3]
            T[:3, 3] = T_gt[k, :3, 3] + t_err[perm[k]]
            new[i] = Estimate(rows[i].scene_id, rows[i].im_id, rows[i].obj_id, rows[i].score, T, rows[i].time)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_results(out, new)
    write_sidecar(sidecar_path(out), dataclasses.replace(side, csv=out.name))
    return sum(len(v) for v in per_instance.values())


def track_comparison(dataset: Path, csv: Path, scenes: Sequence[int], work: Path, preset: str,
                     noise_levels: Sequence[tuple[float, float]], seed: int = 0) -> list[dict]:
    """Per-frame and tracked accuracy on ``csv`` as it is and shuffled in time (``--track``), one row each."""
    from research.front_diagnostics import credit
    from research.protocol import apply_changes
    from tracker.config import load_preset
    from tracker.offline import run_dataset

    work = Path(work)
    shuffled = work / "shuffled" / Path(csv).name
    if not shuffled.is_file():
        shuffle_in_time(dataset, csv, shuffled, seed)
    inputs = {"as measured": Path(csv), "shuffled in time": shuffled}
    folder = {"as measured": "measured", "shuffled in time": "shuffled"}
    rows = [{"estimates": name, "tracker": "per-frame", "csv": path} for name, path in inputs.items()]
    base = load_preset(preset)
    # the motion-noise levels are a twist random walk's: a constant-pose preset runs as it is
    variants = ([(f"noise{nt:g}_{nr:g}", f"{preset}, motion noise {nt:g} / {nr:g}",
                  apply_changes(base, {"motion": {"accel_noise_t": nt, "accel_noise_r": nr}}))
                 for nt, nr in noise_levels] if base.motion.model != "constant_pose" else [("preset", preset, base)])
    for tag, label, cfg in variants:
        for name, path in inputs.items():
            out = work / f"{folder[name]}_{tag}" / f"{preset}_{Path(dataset).name}-test.csv"
            if not out.is_file():
                out.parent.mkdir(parents=True, exist_ok=True)
                run_dataset(Path(dataset), path, cfg, out, scene_ids=list(scenes))
            rows.append({"estimates": name, "tracker": label, "csv": out})
    for row, c in zip(rows, credit(Path(dataset), list(scenes), [r["csv"] for r in rows]), strict=True):
        row.update(recall=c["AR"], precision=c["precision"], mssd=c["mssd"]["credit"], mspd=c["mspd"]["credit"])
    return rows


def format_track_comparison(rows: Sequence[dict]) -> str:
    out = ["| estimates | output | recall / precision | mean credit of matched outputs, MSSD / MSPD |",
           "|---|---|---|---|"]
    out += [f"| {r['estimates']} | {r['tracker']} | {r['recall']:.3f} / {r['precision']:.3f} | "
            f"{r['mssd']:.3f} / {r['mspd']:.3f} |" for r in rows]
    return "\n".join(out)


FIGURE_WINDOWS = (1, 2, 3, 5, 7, 10, 15, 20, 30, 45, 60)


def averaging_figure(dataset: Path, csv: Path, scenes: Sequence[int] | None, path: Path, seed: int = 0) -> Path:
    """The independent samples against the window, per axis, as measured (solid) and shuffled in time (dashed)."""
    import tempfile

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from synth.api import load_error_tracks

    tables = {}
    with tempfile.TemporaryDirectory() as tmp:
        shuffled = Path(tmp) / Path(csv).name
        shuffle_in_time(dataset, csv, shuffled, seed)
        for name, src in (("as measured", Path(csv)), ("shuffled in time", shuffled)):
            tracks, _, _ = load_error_tracks(dataset, src, scenes=scenes, reference="gt")
            tables[name] = averaging_table(tracks, FIGURE_WINDOWS)
    fig, ax = plt.subplots(figsize=(7.0, 4.8))
    for (name, table), ls in zip(tables.items(), ("-", "--"), strict=True):
        for axis, color in zip(AXES, ("tab:blue", "tab:orange", "tab:green", "tab:red"), strict=True):
            n = [table["windows"][str(w)]["independent_samples"][axis] for w in FIGURE_WINDOWS]
            ax.plot(FIGURE_WINDOWS, n, ls, color=color, marker="o", ms=3, label=f"{axis}, {name}")
    ax.plot(FIGURE_WINDOWS, FIGURE_WINDOWS, ":", color="0.5", label="white errors (= window)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("window (frames)")
    ax.set_ylabel("independent samples in the window")
    view = tables["as measured"]["view_change_per_frame_deg"]
    ax.set_title(f"{Path(dataset).name}, scenes {', '.join(map(str, scenes)) if scenes else 'all'}: "
                 f"view change {view:.2f} deg / frame", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    from research.pictures import save_figure

    return save_figure(fig, path)


def _window(text: str) -> int:
    try:
        w = int(text)
    except ValueError:
        w = -1
    if w < 0:
        raise argparse.ArgumentTypeError(f"'{text}' is not a window length (frames >= 1, or 0 for the whole track)")
    return w


def _noise_level(text: str) -> tuple[float, float]:
    try:
        t, r = text.split(":")
        return float(t), float(r)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not accel_noise_t:accel_noise_r (e.g. 0.1:1)") from None


def build_parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(prog="python -m research.error_averaging", description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", type=Path, help="BOP dataset with ground truth")
    ap.add_argument("estimates", type=Path, help="BOP results CSV of a per-frame estimator on it")
    add_scenes_option(ap, what="scenes to analyse")
    ap.add_argument("--windows", type=_window, nargs="+", default=[1, 5, 10, 30, 0],
                    help="window lengths in frames (0: the whole track; default 1 5 10 30 0)")
    ap.add_argument("--figure", type=Path, metavar="PNG", help="draw the independent samples against the window, "
                    "as measured and shuffled in time, to this PNG")
    ap.add_argument("--shuffle-out", type=Path, help="write the estimates with each instance's correct errors "
                    "permuted over time (and their sidecar) to this CSV instead")
    ap.add_argument("--seed", type=int, default=0, help="seed of the permutations (default 0)")
    ap.add_argument("--track", type=Path, metavar="WORK", help="run the tracker on the estimates as they are and "
                    "shuffled (files kept in WORK, reused) and compare the accuracy of its matched outputs")
    ap.add_argument("--preset", default="const-velocity-recall", help="tracker preset for --track")
    ap.add_argument("--motion-noise", type=_noise_level, nargs="+", default=[(0.01, 0.1), (0.1, 1.0), (1.0, 2.0)],
                    help="accel_noise_t:accel_noise_r levels for --track (default 0.01:0.1 0.1:1 1:2)")
    add_common_options(ap)
    return ap


def _run(args: argparse.Namespace) -> int:
    from posecore.errors import UserError
    from synth.api import load_error_tracks

    if args.shuffle_out:
        check_output_path(args.shuffle_out)
        n = shuffle_in_time(args.dataset, args.estimates, args.shuffle_out, args.seed)
        print(f"wrote {args.shuffle_out} ({n} correct estimates given another frame's error)")
        return 0
    if args.figure:
        check_output_path(args.figure)
        print(f"wrote {averaging_figure(args.dataset, args.estimates, args.scenes, args.figure, args.seed)}")
        return 0
    if args.track:
        if args.scenes is None:
            raise UserError("--track: name the scenes (--scenes 3-9: the held-out ones)")
        rows = track_comparison(args.dataset, args.estimates, args.scenes, args.track, args.preset, args.motion_noise,
                                args.seed)
        print(format_track_comparison(rows))
        return 0
    tracks, _, _ = load_error_tracks(args.dataset, args.estimates, scenes=args.scenes, reference="gt")
    print(format_table(f"{args.estimates.name} on {args.dataset.name}", averaging_table(tracks, args.windows)))
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_cli("error_averaging", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
