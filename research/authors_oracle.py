"""``python -m research.authors_oracle``: the paper authors' tracker (github.com/priban42/temporal_pose,
folder ``sam/``) as an external oracle, run on exactly the inputs the project's tracker gets: the same BOP
results CSV, the sidecar's pixel counts and timestamps, and either the sidecar's measured camera poses or the
dataset's true ones (``scene_camera.json``, what the authors' own driver uses).

The command: both trackers' fronts on the held-out scenes of each dataset (:mod:`research.oracle_compare`), the
ablation on the tuning scenes, and the page, JSON and figures of what has been compared so far. Their tracker
is run by :mod:`research.authors_tracker`.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from posecore.errors import UserError
from research import oracle_ablation
from research.authors_tracker import load_authors
from research.holdout import TOLERANCE
from research.oracle_compare import (
    ALL,
    INSTANCES,
    PROJECT_PRESETS,
    Inputs,
    Runner,
    ablation,
    compare,
    number_text,
    rule_points,
    snapshot_inputs,
)

# The paper's points with real CosyPose (design notes, section 7; recall, precision)
PAPER_POINTS: dict[str, dict[str, tuple[float, float]]] = {
    "SynthHOPEStatic": {"paper per-frame": (0.53, 0.69), "paper recall-oriented": (0.74, 0.85),
                        "paper precision-oriented": (0.63, 0.89), "paper short-horizon": (0.54, 0.75)},
    "SynthHOPEDynamic": {"paper per-frame": (0.44, 0.66), "paper recall-oriented": (0.45, 0.76),
                         "paper precision-oriented": (0.41, 0.79), "paper short-horizon": (0.40, 0.71)},
}


# ------------------------------------------------------------------------------------------- reporting
def figure_of(result: dict, path: Path) -> Path:
    """The recall-precision figure of one dataset's comparison."""
    from research.fronts import figure

    pf = result["per_frame"]
    # a candidate's label is a sentence (the page gives it): the legend says "candidate"
    short = {f"{c['tracker']}, {c['label']}": f"{c['tracker']}, candidate" for c in result.get("candidates", [])}
    curves = {}
    for k, v in result["fronts"].items():
        head = next((s for s in short if k.startswith(s)), None)
        curves[f"{short[head] + k[len(head):] if head else k} front"] = v["front"]
    pts = {k: (v["recall"], v["precision"]) for k, v in result["points"].items() if "true camera" not in k}
    return figure(path, f"{result['dataset']}, held-out scenes {result['scenes']} ({result['model']})",
                  (pf["recall"], pf["precision"]), curves, pts, PAPER_POINTS.get(result["dataset"], {}))


def markdown(results: Sequence[dict], ablations: Sequence[dict], commands: Sequence[str]) -> str:
    """The report page: per dataset the fronts' figures and the points, the front gap, the ablation table."""
    lines = ["# The authors' tracker as an oracle, on the same estimates", "",
             "Both trackers on the same per-frame estimates, pixel counts and times (the sidecar of the CSV), "
             "each with the measured camera poses of the sidecar and with the true ones of `scene_camera.json` "
             "(what the authors' driver reads). The authors' tracker is their code (`sam/`), run from the "
             "checkout given with `--authors-src` with the parameters of their `sam/ablation.py` (integration "
             "variance 1e-8: gtsam 4.3 cannot factor their 1e-12). Fronts: 13 x 13 output thresholds (tau_t "
             "1e-10.5..1e-3.5 m^3, tau_r 1e-8..1e-1 rad^3), re-applied to stored runs with each tracker's own "
             "output rule; points: the BOP CSVs scored as `tracker eval` scores them (recall = BOP AR, "
             "precision with the same errors; visib_fract >= 0.05, every frame). A row 'output after "
             f"{'/'.join(map(str, oracle_ablation.POOLED_MIN_MEAS))} measurements, pooled' is one front over the "
             "sweeps of those confirmation counts (`output.min_meas`, an output-rule parameter like the "
             "thresholds); 'tracks on one line of sight suppressed': the project's "
             f"`output.suppress_line_of_sight: {oracle_ablation.LINE_OF_SIGHT:g}`. The project's candidate for "
             "the held-out scenes is "
             "the ablation row whose tuning front lies highest over the compared recall range (mean of its best "
             "precision at recall >= per-frame - 0.10, ..., + 0.14 in steps of 0.02); the front gap tables read "
             f"the front of the shipped presets and the candidate together ('{ALL}').", "",
             "Commands:", "", "```", *commands, "```", ""]
    chosen = {a["dataset"]: "chosen on the tuning scenes (ablation below)" for a in ablations}
    for r in results:
        pf = r["per_frame"]
        lines += [f"## {r['dataset']} ({r['model']}), held-out scenes {r['scenes']}", "",
                  f"![fronts](figures/authors_oracle_{r['dataset']}.png)", "",
                  f"Estimates: `{r.get('estimates', r['detections'])}`. Per-frame: recall {pf['recall']:.3f}, "
                  f"precision {pf['precision']:.3f}."
                  + (f" Candidate {chosen.get(r['dataset'], '(no ablation on this dataset; a fixed choice)')}: "
                     f"{'; '.join(c['label'] for c in r['candidates'])}." if r.get("candidates") else ""), "",
                  "| front | precision at per-frame recall | recall at per-frame precision |", "|---|---|---|"]
        for k, v in r["fronts"].items():
            lines.append(f"| {k} | {number_text(v['precision_at_per_frame_recall'])} | "
                         f"{number_text(v['recall_at_per_frame_precision'])} |")
        lines += ["", "| point | recall | precision |", "|---|---|---|"]
        lines += [f"| {k} | {v['recall']:.3f} | {v['precision']:.3f} |" for k, v in r["points"].items()]
        if r.get("candidate_points"):
            cp = r["candidate_points"]
            pt = cp["per_frame_tuning"]
            lines += ["", f"The candidate's operating points by the paper's rule (recall-oriented: the highest recall "
                      "with precision >= per-frame; precision-oriented: the highest precision with recall >= "
                      f"per-frame), chosen on its pooled front on the tuning scenes {cp['tuning_scenes']} (per-frame "
                      f"there {pt['recall']:.3f} / {pt['precision']:.3f}), and the same thresholds and count on "
                      f"the held-out scenes (per-frame {pf['recall']:.3f} / {pf['precision']:.3f}); flagged where a "
                      f"held-out figure lies more than {TOLERANCE:g} from its tuning one:", "",
                      "| point | tau_t, tau_r, output from measurement | tuning recall / precision | held-out recall "
                      "/ precision | gain over per-frame, tuning / held-out |", "|---|---|---|---|---|"]
            for kind in ("recall", "precision"):
                c = cp[kind]
                t, h = c["tuning"], c["held_out"]
                met = "" if c["meets_rule"] else " (rule not met: the closest point)"
                moved = [m for m in ("recall", "precision") if abs(h[m] - t[m]) > TOLERANCE]
                flag = (f" (flagged: {' and '.join(moved)} {', '.join(f'{h[m] - t[m]:+.3f}' for m in moved)})"
                        if moved else "")
                gain = (f"{t['recall'] - pt['recall']:+.3f} / {t['precision'] - pt['precision']:+.3f} against "
                        f"{h['recall'] - pf['recall']:+.3f} / {h['precision'] - pf['precision']:+.3f}")
                lines.append(f"| {kind}-oriented{met} | {c['tau_t']:.3g}, {c['tau_r']:.3g}, {c['min_meas']} | "
                             f"{t['recall']:.3f} / {t['precision']:.3f} | {h['recall']:.3f} / {h['precision']:.3f}"
                             f"{flag} | {gain} |")
        lines += ["", "Best precision at recall >= R on each front (project / authors):", "",
                  "| R | " + " | ".join(r["gap"]) + " |", "|---|" + "---|" * len(r["gap"])]
        levels = [g["recall"] for g in next(iter(r["gap"].values()))]
        for i, lvl in enumerate(levels):
            cells = [f"{number_text(g[i]['project'])} / {number_text(g[i]['authors'])}" for g in r["gap"].values()]
            if all(c == "- / -" for c in cells):
                break
            lines.append(f"| {lvl:.3f} | " + " | ".join(cells) + " |")
        if r.get("gap_instances"):
            pi = r["per_frame_instances"]
            lines += ["", f"**{INSTANCES.capitalize()}** (the dataset's `test_targets_bop19.json`: per scene, how many "
                      "of each object it holds; `tracker run --scene-instances`): each of the per-frame estimates, "
                      "the authors' outputs (smaller covariance determinant first) and the project's (its score "
                      "order) keeps per image and object only as many as the scene holds; measured camera. "
                      f"Per-frame with it: recall {pi['recall']:.3f}, precision {pi['precision']:.3f}. Best "
                      "precision at recall >= R (project / authors):", "", "| R | project / authors |", "|---|---|"]
            for g in r["gap_instances"]:
                if g["project"] is None and g["authors"] is None:
                    break
                lines.append(f"| {g['recall']:.3f} | {number_text(g['project'])} / {number_text(g['authors'])} |")
        lines.append("")
    for a in ablations:
        pf = a["per_frame"]
        lines += [f"## Ablation: {a['dataset']} ({a['model']}), tuning scenes {a['scenes']}", "",
                  f"Per-frame there: recall {pf['recall']:.3f}, precision {pf['precision']:.3f}. Each row is a "
                  "full sweep; `run` rows track again, `output` rows re-apply another output rule to the "
                  "reference run.", "",
                  "| tracker | candidate | precision at per-frame recall | recall at per-frame precision |",
                  "|---|---|---|---|"]
        lines += [f"| {row['tracker']} | {row['label']} | {number_text(row['precision_at_per_frame_recall'])} | "
                  f"{number_text(row['recall_at_per_frame_precision'])} |" for row in a["rows"]]
        lines.append("")
    return "\n".join(lines)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, float):
        return float(f"{x:.6g}")
    return x


# ------------------------------------------------------------------------------------------------- CLI
def build_parser():
    from posecore.cli import ArgumentParser, add_common_options

    p = ArgumentParser(prog="python -m research.authors_oracle",
                       description="The authors' tracker (their sam/, from --authors-src) and the project's on "
                                   "the same estimates: full output-threshold sweeps on the held-out scenes, "
                                   "fronts (OUT/authors_oracle.json, OUT/figures/authors_oracle_*.png, "
                                   "OUT/authors_oracle.md) and the ablation on the tuning scenes. Run from the "
                                   "repository root.")
    p.add_argument("--authors-src", type=Path, default=None,
                   help="a checkout of github.com/priban42/temporal_pose (the folder holding sam/)")
    p.add_argument("--static", type=Path, help="SynthHOPEStatic-like dataset (constant pose)")
    p.add_argument("--dynamic", type=Path, help="SynthHOPEDynamic-like dataset (constant velocity)")
    p.add_argument("--measurements", type=Path, default=Path("data/measurements"),
                   help="folder of the per-frame estimates: cosypose_{DATASET}-test.csv and its sidecar "
                        "(default data/measurements)")
    p.add_argument("--out", type=Path, default=Path("results"), help="JSON, figures and page (default results)")
    p.add_argument("--work", type=Path, default=Path("data/authors_oracle"),
                   help="runs, sweeps and point CSVs (default data/authors_oracle)")
    p.add_argument("--tune-scenes", type=int, default=3, metavar="N",
                   help="the first N scenes tune (the ablation runs there), the others are held out (default 3)")
    p.add_argument("--ablation", choices=("all", "static", "dynamic", "none"), default="all",
                   help="the datasets whose tuning scenes the ablation runs on (default all)")
    p.add_argument("--workers", type=int, default=1, help="evaluation processes (default 1)")
    add_common_options(p)
    return p


def _run(args) -> int:
    from posecore.cli import check_options, check_output_path
    from research.protocol import split_scenes

    check_options(args, {"workers": (1, None, False), "tune_scenes": (1, None, False)})
    if args.static is None and args.dynamic is None:
        raise UserError("give --static DATASET and/or --dynamic DATASET")
    inputs = []
    ablate = []
    for opt, ds, model in (("--static", args.static, "const-pose"), ("--dynamic", args.dynamic, "const-velocity")):
        if ds is None:
            continue
        ablate.append(args.ablation in ("all", opt[2:]))
        if not Path(ds).is_dir():
            raise UserError(f"{opt} {ds}: no such dataset folder")
        det = Path(args.measurements) / f"cosypose_{Path(ds).name}-test.csv"
        if not det.is_file():
            raise UserError(f"--measurements {args.measurements}: no {det.name} (make measurements writes it)")
        inputs.append(Inputs(Path(ds), det, model, Path(args.work) / Path(ds).name))
    mods = load_authors(args.authors_src)  # refuse before any work
    check_output_path(args.out, "--out", folder=True)
    out = Path(args.out)
    command = " ".join(["python -m research.authors_oracle", *sys.argv[1:]])
    # the dynamic dataset first (the open question is there); the held-out comparisons before the ablation, the
    # page rewritten after each step (all runs, sweeps and scores are kept: a rerun continues where one stopped)
    order = sorted(zip(inputs, ablate, strict=True), key=lambda x: x[0].model != "const-velocity")
    runners = [(Runner(snapshot_inputs(inp), mods, args.workers), with_ablation) for inp, with_ablation in order]
    results: list[dict] = []
    ablations: list[dict] = []
    for runner, _ in runners:  # the held-out comparisons first, then the ablations (the page rewritten after each)
        tune, held = split_scenes(runner.inputs.dataset, args.tune_scenes)
        print(f"{runner.inputs.name}: held-out scenes {held}")
        results.append(compare(runner, held))
        write_outputs(out, results, ablations, command)
    for i, (runner, with_ablation) in enumerate(runners):
        tune, held = split_scenes(runner.inputs.dataset, args.tune_scenes)
        if with_ablation:
            print(f"{runner.inputs.name}: ablation on tuning scenes {tune}")
            ablations.append(ablation(runner, tune))
            # the best project candidate there also gets a held-out front
            best = oracle_ablation.best_candidate(ablations[-1])
        else:  # no ablation here: the recall preset with confirmation counts pooled, a choice made elsewhere
            best = oracle_ablation.pooled_row(runner.inputs.model, PROJECT_PRESETS)
        if best is not None:
            print(f"{runner.inputs.name}: held-out scenes {held}, with the candidate {best['label']}")
            results[i] = compare(runner, held, [best])
            results[i]["candidate_points"] = rule_points(runner, best, tune, held)
        write_outputs(out, results, ablations, command)
    print(f"wrote {out / 'authors_oracle.md'}")
    return 0


def write_outputs(out: Path, results: Sequence[dict], ablations: Sequence[dict], command: str) -> None:
    """The JSON, the figures and the page of what has been compared so far."""
    import json

    (out / "figures").mkdir(parents=True, exist_ok=True)
    for r in results:
        figure_of(r, out / "figures" / f"authors_oracle_{r['dataset']}.png")
    (out / "authors_oracle.json").write_text(json.dumps(_jsonable({"command": command, "comparison": results,
                                                                   "ablation": ablations}), indent=1) + "\n")
    (out / "authors_oracle.md").write_text(markdown(results, ablations, [command]) + "\n")


def main(argv: list[str] | None = None) -> int:
    from posecore.cli import run_cli

    return run_cli("research.authors_oracle", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
