"""The markdown of an experiments run: the main table (mean +- std over seeds), the operating points, the
commands that reproduce each row, and the covariance-model ablation."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from research.protocol import row_config, row_csv_name
from research.writers import jsonable, shipped_preset_for

MARK = "\u2020"  # dagger: the operating-point rule could not be met on the tuning scenes


# ------------------------------------------------------------------------------------------ the report
def _cell(v: dict | None, metric: str) -> str:
    if not v:
        return "-"
    sd = v.get(f"{metric}_std")
    return f"{v[metric]:.3f}" + (f" \u00b1 {sd:.3f}" if sd is not None else "")


def markdown_table(results: Sequence[dict], key: str = "table") -> str:
    """The paper's main table: rows = (estimator, method), columns = recall / precision per dataset; cells
    mean +- std over seeds where there are several; the operating-point marker where the rule was not met."""
    datasets: list[str] = []
    names: list[tuple[str, str]] = []
    for r in results:
        if r["dataset"] not in datasets:
            datasets.append(r["dataset"])
        for n in r[key]:
            if (r.get("estimator", ""), n) not in names:
                names.append((r.get("estimator", ""), n))
    by = {(r.get("estimator", ""), r["dataset"]): r for r in results}
    head = "| estimates | method | " + " | ".join(f"{d} recall | {d} precision" for d in datasets) + " |"
    lines = [head, "|---|---|" + "---|---|" * len(datasets)]
    for est, n in names:
        cells, marked = [], False
        for d in datasets:
            r = by.get((est, d))
            v = r[key].get(n) if r else None
            cells += [_cell(v, "recall"), _cell(v, "precision")]
            marked |= bool(r and any(row["label"] == n and not row["met"] for row in r.get("rows", [])))
        lines.append(f"| {est} | {n}{' ' + MARK if marked else ''} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _reproduce_lines(r: dict, out_dir_text: str) -> list[str]:
    setup = r["_setup"]
    score = r["test_scenes"]
    scenes = ",".join(map(str, score))  # the one --scenes syntax of every command
    det = setup.detections[0]
    lines = [f"### {setup.estimator} on {setup.name} (seed {setup.seeds[0]})", ""]
    if setup.measure_commands:
        lines += ["```", setup.measure_commands[0], "```", ""]
    seed0 = r["per_seed"][0]
    lines.append(f"- per-frame: recall {seed0['per-frame']['recall']:.4f}, precision "
                 f"{seed0['per-frame']['precision']:.4f}: `tracker eval {setup.dataset} {det} --scenes {scenes} "
                 "--breakdown none`")
    for row in r["rows"]:
        tuned = Path(out_dir_text) / "tuned" / f"{setup.tag}_{row['tag']}.yaml"
        preset = shipped_preset_for(row_config(row))
        how = f"--preset {preset}" if preset else f"--config {tuned}"
        out = Path(str(setup.dataset)).parent / "tracked" / row_csv_name(f"{setup.estimator}{row['tag']}", setup.name)
        s = seed0[row["tag"]]
        lines.append(f"- {row['label']}{' ' + MARK if not row['met'] else ''}: recall {s['recall']:.4f}, precision "
                     f"{s['precision']:.4f}: `tracker run {setup.dataset} --detections {det} {how} --scenes "
                     f"{scenes} --out {out}` then `tracker eval {setup.dataset} {out} --scenes {scenes} "
                     "--breakdown none`" + (f" ({tuned} is the same config)" if preset else ""))
    return lines + [""]


def write_report(results: Sequence[dict], out_dir: Path, commands: Sequence[str], out_dir_text: str | None = None
                 ) -> Path:
    """``out_dir/experiments.md`` and ``.json`` (no timings or dates: a rerun on the same inputs writes the same
    bytes). ``out_dir_text``: how to print ``out_dir`` in commands (as the user gave it)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    out_text = out_dir_text or str(out_dir)
    stored = [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]
    (out_dir / "experiments.json").write_text(json.dumps(stored, indent=1, default=jsonable) + "\n")
    seeds = sorted({len(r["per_seed"]) for r in results})
    text = ["# Experiments", "", "Produced by:", "", "```", *commands, "```", "",
            "## Main table", "",
            f"Mean \u00b1 sample standard deviation over {'/'.join(map(str, seeds))} measurement seed(s) of the "
            "per-frame estimates (the rows' configurations chosen on the first seed's tuning scenes, re-run "
            "unchanged on the others); every row scored on the held-out scenes below. "
            f"{MARK}: the operating-point rule could not be met (see the notes). The \u00b1 figures are over "
            "measurement seeds (the simulated estimator's randomness), not a bootstrap over scenes; the datasets are "
            "one dataset seed each, so they do not include the spread of scene draws.", "",
            markdown_table(results), ""]
    notes = []
    for r in results:
        for row in r["rows"]:
            if not row["met"]:
                notes.append(f"- {MARK} {r['estimator']}, {r['dataset']}, {row['label']}: {row['fallback']} "
                             f"(tuning recall {row['tuning']['recall']:.3f}, precision "
                             f"{row['tuning']['precision']:.3f}).")
    if notes:
        text += ["Rows where the rule fell back:", "", *notes, ""]
    from research.holdout import holdout_markdown

    text += holdout_markdown(results)
    others = [e for e in dict.fromkeys(r["estimator"] for r in results) if e != "cosypose"]
    text += [
        "The tracker's measurement covariance model (translation sigmas across / along the camera-to-object ray "
        "in the frame C', rotation isotropic, sigma(n_px) = a exp(-b n_px)) is the model the simulator draws the "
        "default profile's (`cosypose`) errors from: on those rows the tracker knows the form of its input's "
        "noise by construction. " + (
            f"The rows of {', '.join(f'`{e}`' for e in others)} show it on errors of another kind" + (
                " (`cosypose-misspecified`: errors in the camera frame, heavy-tailed, sigma not of that form, at "
                "the same per-frame recall and precision)" if "cosypose-misspecified" in others else "") + "."
            if others else
            "No other estimator in this run (`cosypose-misspecified` is used where `synth measure` bundles it)."),
        ""]
    text += ["## Operating points", ""]
    for r in results:
        seeds_in = r.get("seeds") or {}
        text.append(f"{r['estimator']} on {r['dataset']} (dataset seed {seeds_in.get('dataset')}, measurement seeds "
                    f"{seeds_in.get('measurements')}): chosen on scenes {r['tune_scenes']} of the first seed, scored "
                    f"on {r['test_scenes']}; per-frame on the tuning scenes: recall "
                    f"{r['per_frame_tune']['recall']:.3f}, precision {r['per_frame_tune']['precision']:.3f}.")
        for row in r["rows"]:
            c = row["config"]["output"]
            text.append(f"- {row['label']}{' ' + MARK if not row['met'] else ''}: [{row['variant_label']}] tau_t "
                        f"{c['tau_t']:.3g}, tau_r {c['tau_r']:.3g}, min_meas {c.get('min_meas', 0)} (tuning recall "
                        f"{row['tuning']['recall']:.3f}, "
                        f"precision {row['tuning']['precision']:.3f}): "
                        f"`{Path(out_text) / 'tuned' / (r['estimator'] + '_' + r['dataset'] + '_' + row['tag'])}.yaml`")
        text.append("")
    text += ["## Reproduce a row", "",
             "Each row's first-seed value from shipped files (a shipped preset where one holds the same config, "
             "else the tuned config that `make experiments` wrote); the tracker on the scoring scenes only gives "
             "the same per-scene output as on all scenes. The other seeds: the same commands on "
             "`synth measure ... --seed S` output.", ""]
    for r in results:
        text += _reproduce_lines(r, out_text)
    text += ["Scores: BOP AR (mean recall over VSD, MSSD, MSPD and their thresholds) and precision (matched / "
             "submitted estimates, same errors and thresholds), every frame, GT instances with visib_fract >= 0.05. "
             "Variants in brackets are the motion-model changes the rule chose (`authors` = none: the "
             "authors' values). Figures in `figures/`: PR fronts of the sweeps on the tuning scenes with the chosen "
             "points (`*_pr.png`), overlays of the first scored scene (per-frame estimates red, tracker green), and "
             "the figure-1 plot (`*_figure1.png`). What limits the dynamic results: `dynamic_analysis.md`.", ""]
    path = out_dir / "experiments.md"
    path.write_text("\n".join(text))
    return path


def ablation_markdown(ablations: Sequence[dict]) -> list[str]:
    """The covariance-model ablation section of ``experiments.md``: one table per ablation, the marker's
    note where a rule was not met."""
    lines = ["", "## Covariance-model ablation", ""]
    for ab in ablations:
        lines.append(f"{ab['dataset']} ({ab['estimator']} estimates, first seed; {ab['model']} motion model "
                     f"[{ab['variant']}]; tuned on scenes {ab['tune_scenes']}, scored on {ab['test_scenes']}):")
        lines.append("")
        lines.append(markdown_table([ab]))
        lines.append("")
    if any(not row["met"] for ab in ablations for row in ab["rows"]):
        lines += [f"{MARK}: no operating point met the rule on the tuning scenes; the closest one is shown "
                  "(the highest precision for recall-oriented, the highest recall for precision-oriented).", ""]
    return lines
