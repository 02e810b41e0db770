"""The closed-loop results over many seeds, from one command: every seed's ``pandaloop run`` (videos off) into
``--out/seedN``, then the table of medians and interquartile ranges per variant (markdown) into ``--table``.

Held-out results (results/robot.md): ``make robot-results`` (the first 10 seeds of 0-19 whose scenario the
Panda can reach). Training (the tracker's robot settings chosen by the rule in ``choose`` on the first 10
reachable seeds of 100-119): ``make robot-training``.

The candidates of ``--train`` differ only in the tracker variant's settings; the per-frame run of a seed does not
depend on them and is run once per seed. Nothing here reads the held-out seeds' results.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from pandaloop.config import load_run_config
from pandaloop.loop import LoopStopped
from pandaloop.outputs import LABELS
from pandaloop.run import run_scenario
from posecore.errors import ConfigError

# the candidates for the robot's use of the tracker (--train): motion model and process noise for a slowly
# moving box at 5 Hz, and the predicted-uncertainty bound of the hold; each a list of robot config overrides
TRACKER_SET = "output.tau_t=3e-4, output.tau_r=0.02, tracks.max_unseen_s=2.5"


def _candidate(preset: str, *sets: str) -> list[str]:
    # stages 1-3 keep a valid followed track however long it goes unmeasured (stage 4 chooses that); every
    # candidate gets the 20 deg rotation gate of the SynthHOPEStatic recall preset (the estimator's view-locked
    # rotation errors on this box reach 10-20 deg)
    return [f"tracker_preset={preset}", f"tracker_set=[{', '.join(('association.gate_r_deg=20', TRACKER_SET, *sets))}]",
            "tracker_hold_sigma_t=0.15", "tracker_switch_stale_s=600"]


# the paper's presets (fixed; the dataset presets move when they are tuned again)
CV, CP = "authors-const-velocity-recall", "authors-const-pose-recall"
CANDIDATES: dict[str, list[str]] = {
    "cv (preset noise), hold 0.15 m": _candidate(CV),
    "cv, angular noise / 10, hold 0.15 m": _candidate(CV, "motion.accel_noise_r=0.1"),
    # the box turns slowly (0.05 rad/s waypoints) and its rotation estimates are view-locked: a rotation that
    # hardly changes its rate, while the translation follows the path's bursts (0.1-0.3 m/s, ~0.3 m/s^2)
    "cv, angular noise 1e-3, hold 0.15 m": _candidate(CV, "motion.accel_noise_r=1e-3"),
    "cv, noise 1e-2 t, 1e-3 r, hold 0.15 m": _candidate(CV, "motion.accel_noise_t=1e-2", "motion.accel_noise_r=1e-3"),
    # the covariance model's depth sigma (18 mm at this box's ~14,000 pixels) against the estimator's few mm
    "cv, angular noise 1e-3, depth sigma / 4, hold 0.15 m": _candidate(
        CV, "motion.accel_noise_r=1e-3", "covariance.z_a=5.5e-3"),
    "const pose (walk 1e-3 m^2/s, 1e-2 rad^2/s), hold 0.15 m": _candidate(
        CP, "motion.pose_noise_t=1e-3", "motion.pose_noise_r=1e-2"),
    # a faster walk follows the box with less lag but its covariance grows past the output thresholds between
    # two 5 Hz updates: thresholds loosened with it
    "const pose (walk 1e-2 m^2/s, 1e-1 rad^2/s, thresholds x10), hold 0.15 m": _candidate(
        CP, "motion.pose_noise_t=1e-2", "motion.pose_noise_r=1e-1", "output.tau_t=3e-3", "output.tau_r=0.2"),
}
HOLDS = (0.08, 0.15, 0.3)  # stage 2: the hold bound for the stage-1 winner
SWITCHES = (0.6, 1.0)  # stage 3: leave a followed track unmeasured this long (tracker_switch_stale_s; default never)
STAGE1_BLENDS = (0.2, 0.4)  # stage 1: the update blend (reference_blend_s) with every motion candidate


def run_seed(config: str, seed: int, out: Path, sets: list[str], variants: list[str] | None,
             duration: float | None) -> dict:
    """One seed's run (reused when ``out/summary.json`` is there with the same settings); its summary."""
    key = {"config": config, "seed": seed, "sets": sets, "variants": variants, "duration": duration}
    done = out / "summary.json"
    if done.exists() and (out / "settings.json").exists() and json.loads((out / "settings.json").read_text()) == key:
        return json.loads(done.read_text())
    cfg = load_run_config(config, sets)
    cfg = replace(cfg, seed=seed, video=False)
    if variants:
        cfg = replace(cfg, variants=tuple(variants))
    if duration:
        cfg = replace(cfg, duration=duration)
    try:
        run_scenario(cfg, out, f"{config} seed {seed}", overwrite=True)
    except LoopStopped as exc:
        print(f"<!-- {exc} -->", flush=True)
    (out / "settings.json").write_text(json.dumps(key) + "\n")
    return json.loads(done.read_text())


def figures(m: dict) -> dict[str, float]:
    """The table's figures of one variant's summary."""
    ph, r, lim, nv = m["phases"], m["reference"], m["limits"], m["no_valid_reference"]
    whole = np.sqrt(sum(ph[p]["err_t_rms_mm"] ** 2 * ph[p]["duration_s"] for p in ph if ph[p]["duration_s"] > 0)
                    / sum(ph[p]["duration_s"] for p in ph))
    f = {"unsafe": r["unsafe_jumps"], "jump_t_max": r["jump_t_max_mm"], "jump_t_p99": r["jump_t_p99_mm"],
         "jump_r_max": r["jump_r_max_deg"], "acc_rms": m["hand_acc_lin_rms"], "acc_p99": m["hand_acc_lin_p99"],
         "acc_max": m["hand_acc_lin_max"], "acc_r_p99": m["hand_acc_ang_p99"],
         "rate_p99": m["requested_torque_rate_p99"], "rate_max": m["requested_torque_rate_max"],
         "rate_s": lim["rate_limited_s"], "engage": lim["rate_limit_engagements"],
         "stop": float(bool(lim["would_stop"])), "stopped": float(bool(m["stopped"])),
         "vis_t": ph["visible"]["err_t_rms_mm"], "vis_t95": ph["visible"]["err_t_p95_mm"],
         "vis_r": ph["visible"]["err_r_rms_deg"], "part_t": ph["partial"]["err_t_rms_mm"],
         "occ_t": ph["occluded"]["err_t_rms_mm"], "occ_r": ph["occluded"]["err_r_rms_deg"], "all_t": float(whole),
         "ref_vis_t": r["phases"]["visible"]["err_t_rms_mm"], "ref_occ_t": r["phases"]["occluded"]["err_t_rms_mm"],
         "noinit": nv["not_initialised_s"], "nocc": nv["occluded_or_missed_s"], "nrej": nv["rejected_s"],
         "rtf": m["real_time_factor"] or float("nan"), "rtf_cpu": m.get("real_time_factor_cpu") or float("nan")}
    return {k: float("nan") if v is None else float(v) for k, v in f.items()}


COLUMNS = [  # (header, key, digits)
    ("unsafe jumps / run", "unsafe", 0), ("jump per update max (mm)", "jump_t_max", 0),
    ("jump p99 (mm)", "jump_t_p99", 1), ("hand acc p99 (m/s^2)", "acc_p99", 2),
    ("hand acc max (m/s^2)", "acc_max", 2), ("hand ang acc p99 (rad/s^2)", "acc_r_p99", 1),
    ("torque rate asked p99 / max (N m/s)", ("rate_p99", "rate_max"), 0),
    ("at rate limit (s) / engagements", ("rate_s", "engage"), 2), ("runs a Panda would stop", "stop", -1),
    ("hand err t RMS visible (mm)", "vis_t", 0), ("angle visible (deg)", "vis_r", 1),
    ("hand err t RMS occluded (mm)", "occ_t", 0), ("hand err t RMS whole run (mm)", "all_t", 0),
    ("no valid ref: not init / occluded / rejected (s)", ("noinit", "nocc", "nrej"), 1),
    ("real-time factor, wall / CPU", ("rtf", "rtf_cpu"), 2),
]


def _cell(vals: list[float], digits: int) -> str:
    a = np.asarray(vals, float)
    a = a[np.isfinite(a)]
    if not a.size:
        return "-"
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return f"{med:.{digits}f} [{q1:.{digits}f}, {q3:.{digits}f}]"


def median_table(rows: dict[str, list[dict]]) -> str:
    """Median [25 %, 75 %] over seeds per variant; ``stop`` as a count of runs."""
    head = "| variant | " + " | ".join(h for h, _, _ in COLUMNS) + " |\n|---|" + "---|" * len(COLUMNS) + "\n"
    out = []
    for name, rs in rows.items():
        cells = []
        for _, key, d in COLUMNS:
            if d < 0:
                cells.append(f"{int(sum(r[key] for r in rs))} of {len(rs)}")
            elif isinstance(key, tuple):
                cells.append(" / ".join(_cell([r[k] for r in rs], 0 if k == "engage" else d) for k in key))
            else:
                cells.append(_cell([r[key] for r in rs], d))
        out.append(f"| {LABELS.get(name, name)} | " + " | ".join(cells) + " |")
    return head + "\n".join(out) + "\n"


def seed_table(per_seed: dict[int, dict[str, dict]]) -> str:
    """A few figures per seed and variant."""
    keys = [("unsafe jumps", "unsafe", 0), ("hand acc p99", "acc_p99", 2), ("at rate limit (s)", "rate_s", 2),
            ("hand err t vis / occl (mm)", ("vis_t", "occ_t"), 0), ("angle vis (deg)", "vis_r", 1),
            ("ref err t vis / occl (mm)", ("ref_vis_t", "ref_occ_t"), 0),
            ("real-time factor, wall / CPU", ("rtf", "rtf_cpu"), 2)]
    head = "| seed | variant | " + " | ".join(h for h, _, _ in keys) + " |\n|---|---|" + "---|" * len(keys) + "\n"
    out = []
    for seed, vs in per_seed.items():
        for name, f in vs.items():
            cells = [" / ".join(f"{f[k]:.{d}f}" for k in key) if isinstance(key, tuple) else f"{f[key]:.{d}f}"
                     for _, key, d in keys]
            out.append(f"| {seed} | {LABELS.get(name, name)}{' (stopped)' if f['stopped'] else ''} | "
                       + " | ".join(cells) + " |")
    return head + "\n".join(out) + "\n"


def realtime_line(per_seed: dict[int, dict[str, dict]]) -> str:
    """The tracker loop's real-time factor over the ground-truth loop's of the same run, per seed."""
    both = [vs for vs in per_seed.values() if "tracker" in vs and "ground_truth" in vs]
    if not both:
        return ""
    out = []
    for key, what in (("rtf", "wall clock"), ("rtf_cpu", "CPU")):
        r = np.array([vs["tracker"][key] / vs["ground_truth"][key] for vs in both])
        out.append(f"{what}: median {np.median(r):.2f} (min {r.min():.2f}), {int((r >= 0.9).sum())} of {r.size} "
                   "seeds >= 0.9")
    return "\nTracker loop's real-time factor over the ground-truth loop's, same run: " + "; ".join(out) + ".\n"


def choose(results: dict[str, list[dict]], base: list[dict]) -> str:
    """The rule, stated before any run: among the candidates with no unsafe jump on any training seed and no
    more runs a real Panda would stop than the per-frame reference has, the lowest median over the seeds of the
    whole-run hand translation error divided by the per-frame run's on the same seed (paired: the seeds differ
    in difficulty far more than the candidates do); within 0.02 of it, the lower median p99 hand acceleration."""
    stops = sum(b["stop"] for b in base)
    ok = {n: rs for n, rs in results.items()
          if all(r["unsafe"] == 0 for r in rs) and sum(r["stop"] for r in rs) <= stops} or results
    med = {n: float(np.median([r["all_t"] / b["all_t"] for r, b in zip(rs, base, strict=True)]))
           for n, rs in ok.items()}
    best = min(med.values())
    near = [n for n in ok if med[n] <= best + 0.02]
    return min(near, key=lambda n: float(np.median([r["acc_p99"] for r in ok[n]])))


def usable_seeds(args: argparse.Namespace, skipped: list[str]) -> list[int]:
    """The first ``--count`` seeds of ``--seeds`` whose scenario builds (the Panda reaches the whole path);
    the others' reasons appended to ``skipped``."""
    from pandaloop.loop import build_scenario

    out: list[int] = []
    for seed in args.seeds:
        if args.count is not None and len(out) >= args.count:
            break
        cfg = replace(load_run_config(args.config, args.set), seed=seed)
        if args.duration:
            cfg = replace(cfg, duration=args.duration)
        try:
            build_scenario(cfg, f"seed {seed}")
        except ConfigError as exc:
            skipped.append(str(exc).split(": the hand pose")[0] + ": out of the Panda's reach")
            continue
        out.append(seed)
    return out


def _tag(name: str, sets: list[str]) -> str:
    """A candidate's run folder: its name made a file name, and a digest of its settings (two names may share
    their first 60 characters)."""
    digest = hashlib.sha1(json.dumps(sets).encode()).hexdigest()[:8]
    return "".join(c if c.isalnum() else "_" for c in name)[:60] + "-" + digest


def train(args: argparse.Namespace, seeds: list[int]) -> list[str]:
    """Stages 1-3 of the tracker settings' choice on the training seeds; the lines of the training table."""
    lines: list[str] = []
    results: dict[str, list[dict]] = {}
    base: dict[int, dict] = {}
    # stage 1: motion model and noise, each with the default blend and a longer one (a longer blend lowers the
    # torque rates a velocity model's corrections ask for, at little lag: its extrapolation is kept)
    stage1 = {f"{name}, blend {b} s": sets + [f"reference_blend_s={b}"] for name, sets in CANDIDATES.items()
              for b in STAGE1_BLENDS}

    def run_all(cands: dict[str, list[str]]) -> None:
        for seed in seeds:
            if seed not in base:
                s = run_seed(args.config, seed, args.out / f"seed{seed}-per_frame", args.set, ["per_frame"],
                             args.duration)
                base[seed] = figures(s["variants"]["per_frame"])
            for i, (name, sets) in enumerate(cands.items()):
                s = run_seed(args.config, seed, args.out / f"seed{seed}-{_tag(name, sets)}", args.set + sets,
                             ["tracker"], args.duration)
                results.setdefault(name, []).append(figures(s["variants"]["tracker"]))
                print(f"seed {seed} candidate {i + 1}/{len(cands)} {name}: whole-run hand err "
                      f"{results[name][-1]['all_t']:.1f} mm", file=sys.stderr, flush=True)

    def pick(names) -> str:
        return choose({n: results[n] for n in names}, list(base.values()))

    run_all(stage1)
    first = pick(stage1)
    known = dict(stage1)
    # stage 2, the hold bound: a constant-pose track does not extrapolate, its hold bound changes nothing
    holds = () if first.startswith("const pose") else [h for h in HOLDS if h != 0.15]
    stage2 = {first.replace("hold 0.15 m", f"hold {h} m"):
              [s.replace("tracker_hold_sigma_t=0.15", f"tracker_hold_sigma_t={h}") for s in known[first]]
              for h in holds}
    run_all(stage2)
    second = pick([first, *stage2])
    known |= stage2
    stage3 = {f"{second}, leave a stale followed track after {w} s": known[second] + [f"tracker_switch_stale_s={w}"]
              for w in SWITCHES}
    run_all(stage3)
    final = pick([second, *stage3])
    sets = (known | stage3)[final]
    lines.append(f"Seeds {seeds}; stage 1 (motion model / noise, hold 0.15 m, update blend {STAGE1_BLENDS} s) "
                 f"chose **{first}**; stage 2 (hold bound {HOLDS}; skipped for constant pose) chose **{second}**; "
                 f"stage 3 (a followed track left when unmeasured for {SWITCHES} s while another is measured, or "
                 f"never) chose **{final}**: `{' '.join(sets)}`.\n\n"
                 f"Rule ({choose.__doc__.split(':', 1)[1].strip()})\n")
    lines.append(median_table({"per_frame": list(base.values())} | results))
    lines.append("\nRows: per-frame, then each candidate's tracker run (median [25 %, 75 %] over the seeds).\n")
    lines.append(rule_table(results, list(base.values())))
    return lines


def rule_table(results: dict[str, list[dict]], base: list[dict]) -> str:
    """What the rule reads, per candidate: the paired whole-run ratio and whether it may be chosen."""
    stops = sum(b["stop"] for b in base)
    rows = ["The rule's figures (median over the seeds of the ratio to the per-frame run of the same seed):\n",
            "| candidate | whole-run hand err / per-frame | visible | occluded | hand acc p99 / per-frame | "
            f"unsafe jumps (max) | runs a Panda would stop (per-frame: {stops:.0f}) |", "|---|---|---|---|---|---|---|"]

    def ratio(rs: list[dict], k: str) -> float:
        return float(np.median([r[k] / b[k] for r, b in zip(rs, base, strict=True)]))

    for name, rs in results.items():
        rows.append(f"| {name} | {ratio(rs, 'all_t'):.3f} | {ratio(rs, 'vis_t'):.3f} | {ratio(rs, 'occ_t'):.3f} | "
                    f"{ratio(rs, 'acc_p99'):.3f} | {max(r['unsafe'] for r in rs):.0f} | "
                    f"{sum(r['stop'] for r in rs):.0f} |")
    return "\n".join(rows) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", required=True, help="candidate seeds, in order")
    ap.add_argument("--count", type=int, default=None, help="use the first COUNT seeds of --seeds whose scenario "
                    "the Panda can reach (a seed whose path leaves its reach is skipped, and listed)")
    ap.add_argument("--out", type=Path, required=True, help="a folder per seed (reused when already run)")
    ap.add_argument("--table", type=Path, required=True, help="markdown file written")
    ap.add_argument("--config", default="panda_tracking")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (all runs)")
    ap.add_argument("--duration", type=float, default=None, help="simulated s per run (shorter tuning runs)")
    ap.add_argument("--train", action="store_true", help="choose the tracker settings among CANDIDATES")
    ap.add_argument("--figures", type=Path, default=None, help="copy the first seed's figures here")
    args = ap.parse_args()
    skipped: list[str] = []
    seeds = usable_seeds(args, skipped)
    lines = [f"Command: `PYTHONPATH=. LP_NUM_THREADS=1 .venv/bin/python scripts/robot_results.py "
             f"{' '.join(sys.argv[1:])}`\n"]
    if args.train:
        lines += train(args, seeds)
    else:
        rows: dict[str, list[dict]] = {}
        per_seed: dict[int, dict[str, dict]] = {}
        for seed in seeds:
            s = run_seed(args.config, seed, args.out / f"seed{seed}", args.set, None, args.duration)
            per_seed[seed] = {n: figures(m) for n, m in s["variants"].items()}
            for n, f in per_seed[seed].items():
                rows.setdefault(n, []).append(f)
            print(f"seed {seed} done (load average {os.getloadavg()[0]:.1f})", file=sys.stderr, flush=True)
        lines.append(f"Seeds {seeds}: median [25 %, 75 %] over the seeds.\n")
        lines.append(median_table(rows))
        lines.append(realtime_line(per_seed))
        lines.append("\nPer seed:\n")
        lines.append(seed_table(per_seed))
        if args.figures:
            args.figures.mkdir(parents=True, exist_ok=True)
            first = args.out / f"seed{seeds[0]}"
            for name in ("errors.png", "control.png", "jumps.png"):
                shutil.copy(first / name, args.figures / f"seed{seeds[0]}_{name}")
    if skipped:
        lines.append("\nSkipped (the scenario of that seed is out of the Panda's reach): " + "; ".join(skipped) + "\n")
    args.table.parent.mkdir(parents=True, exist_ok=True)
    args.table.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
