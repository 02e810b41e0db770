"""The experiment protocol: operating-point rule and its fallback marker, exact re-thresholding of stored runs,
tuned configs written under the output folder and reproducible with `tracker run --config` + `tracker eval`,
the refusal to score on tuning scenes, mean +- std over measurement seeds, a tiny end to end."""

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from posecore.errors import UserError
from research.experiments import experiment_result, mean_std, summarize
from research.operating_point import OperatingPoint, choose, meets_rule, pareto_front
from research.protocol import ExperimentSetup, split_scenes, with_output
from research.sweep import TrackOutputs
from research.tables import MARK, markdown_table
from tracker.config import PRESETS_DIR, config_yaml, load_config, load_preset, preset_names

REPO = Path(__file__).resolve().parents[2]


def test_operating_point_rule_is_the_papers():
    pts = [OperatingPoint(1, 1, 0.80, 0.60), OperatingPoint(2, 2, 0.70, 0.72), OperatingPoint(3, 3, 0.55, 0.90),
           OperatingPoint(4, 4, 0.40, 0.95)]
    ch = choose(pts, per_frame=(0.50, 0.70))
    assert ch["recall"].tau_t == 2  # highest recall with precision >= 0.70
    assert ch["precision"].tau_t == 3  # highest precision with recall >= 0.50
    assert all(meets_rule(k, ch[k], (0.50, 0.70)) for k in ch)
    assert [p.tau_t for p in pareto_front([*pts, OperatingPoint(5, 5, 0.5, 0.5)])] == [4, 3, 2, 1]


def test_rule_that_cannot_be_met_falls_back_and_says_so():
    pts = [OperatingPoint(1, 1, 0.30, 0.60), OperatingPoint(2, 2, 0.20, 0.65)]
    ch = choose(pts, per_frame=(0.50, 0.70))  # no point reaches precision 0.70 nor recall 0.50
    assert ch["recall"].tau_t == 2 and not meets_rule("recall", ch["recall"], (0.50, 0.70))  # highest precision
    assert ch["precision"].tau_t == 1 and not meets_rule("precision", ch["precision"], (0.50, 0.70))


def test_seeds_give_mean_and_sample_std():
    per_seed = [{"a": {"recall": 0.5, "precision": 0.7}}, {"a": {"recall": 0.6, "precision": 0.7}},
                {"a": {"recall": 0.7, "precision": 0.7}}]
    s = summarize(per_seed)["a"]
    assert s["n"] == 3 and s["recall"] == pytest.approx(0.6) and s["recall_std"] == pytest.approx(0.1)
    assert s["precision_std"] == pytest.approx(0.0)
    assert mean_std([0.4]) == (0.4, None)


def test_scoring_scenes_must_not_be_tuning_scenes(tmp_path):
    from posebop.layout import DatasetLayout

    for sid in range(3):
        (tmp_path / "test" / f"{sid:06d}").mkdir(parents=True)
    assert DatasetLayout(tmp_path).scene_ids() == [0, 1, 2]
    assert split_scenes(tmp_path, 1) == ([0], [1, 2])
    assert split_scenes(tmp_path, 1, [2]) == ([0], [2])
    with pytest.raises(UserError, match=r"scoring scenes \[0\] are tuning scenes"):
        split_scenes(tmp_path, 1, [0, 2])
    with pytest.raises(UserError, match="leave no scene to score"):
        split_scenes(tmp_path, 3)
    with pytest.raises(UserError, match=r"no scene\(s\) \[7\]"):
        split_scenes(tmp_path, 1, [7])


def test_tuned_config_yaml_reads_back_float_for_float(tmp_path):
    cfg = with_output(load_preset("authors-const-velocity-recall"), 1.78e-03, 3.16e-10)
    text = config_yaml(cfg, ["First line: what it is.", "Where the values came from, " * 8])
    assert text.startswith("# First line: what it is.\n# Where") and all(len(ln) <= 120 for ln in text.splitlines())
    p = tmp_path / "c.yaml"
    p.write_text(text)
    back = load_config(p)
    assert back.to_dict() | {"name": ""} == cfg.to_dict() | {"name": ""}
    assert back.output.tau_r == 3.16e-10  # the exact float, not a rounded one
    # only what the config changes from the defaults is written, so a changed default reaches it
    body = [ln for ln in text.splitlines() if not ln.startswith("#")]
    assert "tau_r: 3.16e-10" in "\n".join(body) and "xy_a" not in text and len(body) < 20


def test_presets_hold_their_changes_and_show_resolved(capsys):
    import yaml

    from posecore.config import to_dict
    from tracker.cli import main
    from tracker.config import TrackerConfig, config_changes
    from tracker.config import merge as merge_config

    for name in preset_names():
        body = [ln for ln in (PRESETS_DIR / f"{name}.yaml").read_text().splitlines() if not ln.startswith("#")]
        changes = config_changes(load_preset(name))
        assert len(body) <= 1 + sum(1 + len(v) if isinstance(v, dict) else 1 for v in changes.values())
    assert main(["presets", "--show", "const-velocity-recall"]) == 0
    shown = capsys.readouterr().out
    assert "xy_a:" in shown and "model: constant_velocity" in shown
    back = merge_config(TrackerConfig(name="const-velocity-recall"), yaml.safe_load(shown), "shown")
    assert to_dict(back) == to_dict(load_preset("const-velocity-recall"))
    assert main(["presets", "--show", "nosuch"]) == 2


def test_shipped_presets_authors_values_and_descriptions(capsys):
    from tracker.cli import main

    a = {n: load_preset(n) for n in preset_names() if n.startswith("authors-")}
    assert set(a) == {"authors-const-pose-recall", "authors-const-pose-precision", "authors-const-velocity-recall",
                      "authors-const-velocity-precision"}
    # design notes section 7, SI units
    cp, cv = a["authors-const-pose-recall"], a["authors-const-velocity-recall"]
    assert (cp.motion.pose_noise_t, cp.motion.pose_noise_r, cp.output.tau_t, cp.output.tau_r) == (1e-8, 1e-7, 2.5e-5,
                                                                                                    1.2e-4)
    assert a["authors-const-pose-precision"].output.tau_r == 1.25e-5
    assert (cv.motion.accel_noise_t, cv.motion.accel_noise_r, cv.output.tau_t, cv.output.tau_r) == (0.1, 1.0, 5e-6,
                                                                                                     1.87e-3)
    assert a["authors-const-velocity-precision"].output.tau_r == 9.37e-4
    assert all(c.association.gate_r_deg == 10.0 and c.graph.horizon == 30 for c in a.values())
    for name in preset_names():
        text = (PRESETS_DIR / f"{name}.yaml").read_text()
        assert text.startswith("# "), name
        if not name.startswith("authors-") and name != "passthrough":
            assert "Source:" in text and "tuned" in text.splitlines()[0], name  # says where its values came from
    assert "holds the authors" not in (PRESETS_DIR / "const-pose-recall.yaml").read_text()
    assert main(["presets"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(preset_names())
    assert all(len(ln.split(maxsplit=1)) == 2 for ln in lines)  # name + its one-line description


def test_shipped_tuned_presets_agree_with_the_results_they_were_copied_from():
    from research.writers import SHIPPED_TUNED

    # each tuned preset names the results/tuned file it is a copy of; once `make experiments` has written that
    # file, the two must hold the same config (a stale preset fails here: copy the file over it)
    checked = 0
    for name, src in SHIPPED_TUNED.items():
        assert f"results/tuned/{src}.yaml" in (PRESETS_DIR / f"{name}.yaml").read_text(), name
        path = REPO / "results" / "tuned" / f"{src}.yaml"
        if path.is_file():
            want = load_config(path).to_dict() | {"name": ""}
            assert load_preset(name).to_dict() | {"name": ""} == want, f"{name} differs from {path}"
            checked += 1
    if not checked:
        pytest.skip("no results/tuned file yet (make experiments writes them)")


# ------------------------------------------------------------------------------------ on a tiny dataset
def _tiny(tmp_path: Path, scenes: int = 2, seeds: tuple[int, ...] = (3,)) -> tuple[Path, list[Path]]:
    from synth.generate import generate_dataset
    from synth.measure import load_profile, measure_dataset
    from tests.synth.conftest import tiny_config

    root = tmp_path / "Exp"
    generate_dataset(tiny_config("name=Exp", f"scenes={scenes}", "scene.frames=8", "scene.objects.count=[3, 3]",
                                 "seed=7"), root, progress=False)
    csvs = []
    for s in seeds:
        rep = measure_dataset(root, load_profile("cosypose"), tmp_path / f"meas{s}", seed=s, progress=False)
        csvs.append(rep.csv)
    return root, csvs


def _rows_without_time(csv: Path) -> list[str]:
    return [ln.rsplit(",", 1)[0] for ln in csv.read_text().splitlines()]


def _deeper(T_co: np.ndarray, factor: float) -> np.ndarray:
    T = np.array(T_co, dtype=float)
    T[:3, 3] *= factor
    return T


def test_rethresholding_a_stored_run_gives_the_trackers_csv_exactly(tmp_path):
    from posebop.models import read_models_info
    from posebop.results import read_results, write_results
    from tracker.offline import run_dataset

    root, (measured,) = _tiny(tmp_path)
    radius = {i: m.bounding_sphere_radius for i, m in read_models_info(root / "models/models_info.json").items()}
    # every estimate of one object again at 1.4x its depth along the same view ray (a gross depth error: a track
    # of its own, farther than the 3D radius), so that the line-of-sight rule has duplicates to act on; no sidecar
    rows, _ = read_results(measured)
    label = rows[0].obj_id
    deeper = [dataclasses.replace(e, score=0.5 * e.score, T_co=_deeper(e.T_co, 1.4)) for e in rows if e.obj_id == label]
    csv = tmp_path / "dup_Exp-test.csv"
    write_results(csv, rows + deeper)
    loose = with_output(load_preset("authors-const-pose-recall"), 1e-3, 1e-1)
    run_dataset(root, csv, loose, tmp_path / "loose_Exp-test.csv")
    outputs = TrackOutputs.from_h5(tmp_path / "loose_Exp-test.h5")
    rows = {}
    for tau_t, tau_r, n, sight in ((1e-3, 1e-1, 0, 0.0), (1e-4, 1e-2, 0, 0.0), (3e-6, 2e-3, 0, 0.0),
                                   (1e-3, 1e-1, 4, 0.0), (1e-3, 1e-1, 0, 0.5)):
        cfg = with_output(loose, tau_t, tau_r, n)  # n: the confirmation count output.min_meas
        cfg = dataclasses.replace(cfg, output=dataclasses.replace(cfg.output, suppress_line_of_sight=sight))
        direct = tmp_path / "direct_Exp-test.csv"
        run_dataset(root, csv, cfg, direct)
        again = tmp_path / "again_Exp-test.csv"
        write_results(again, outputs.estimates_of(cfg, radius))
        rows[(tau_t, tau_r, n, sight)] = _rows_without_time(direct)
        assert rows[(tau_t, tau_r, n, sight)] == _rows_without_time(again)  # R, t and score to the last digit
        assert len(rows[(tau_t, tau_r, n, sight)]) > 1
    # the line-of-sight rule removed the deeper duplicates' outputs (kept: the 3D rule alone)
    assert len(rows[(1e-3, 1e-1, 0, 0.5)]) < len(rows[(1e-3, 1e-1, 0, 0.0)])


def test_tuning_marks_and_reports_rows_whose_rule_was_not_met(tmp_path):
    root, csvs = _tiny(tmp_path)
    setup = ExperimentSetup("Exp", root, tuple(csvs), ("const-pose",), n_tune=1)
    res = experiment_result(setup, tmp_path / "work", workers=1, log=lambda *_: None)
    assert [r["tag"] for r in res["rows"]] == ["const-pose-recall", "const-pose-precision", "short-horizon"]
    pf = (res["per_frame_tune"]["recall"], res["per_frame_tune"]["precision"])
    for row in res["rows"]:
        op = OperatingPoint(row["config"]["output"]["tau_t"], row["config"]["output"]["tau_r"],
                            row["tuning"]["recall"], row["tuning"]["precision"])
        assert row["met"] == meets_rule(row["kind"], op, pf)
        assert (row["fallback"] is None) == row["met"]
    # the same result where the per-frame estimates were better than any operating point
    res["rows"][0] = {**res["rows"][0], "met": False, "fallback": "no operating point reached ..."}
    table = markdown_table([res])
    assert f"| const-pose (recall) {MARK} |" in table and f"| const-pose (precision) {MARK} |" not in table


def test_make_experiments_writes_tuned_configs_outside_the_package_and_a_row_reproduces(tmp_path, capsys):
    from poseeval.scoring import EvalSettings, evaluate
    from research.experiments import run_experiments
    from tracker.cli import main

    def package_state():
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(PRESETS_DIR.iterdir())}

    before = package_state()
    root, csvs = _tiny(tmp_path, scenes=3, seeds=(3, 4))
    out, work = tmp_path / "results", tmp_path / "work"
    logs: list[str] = []
    path = run_experiments((root, csvs), None, out, workers=1, n_tune=1, ablation=False, video_dir=work,
                           commands=["python -m research (test)"], log=logs.append)
    assert package_state() == before  # nothing written into tracker/presets
    tuned = sorted(p.name for p in (out / "tuned").iterdir())
    assert tuned == [f"cosypose_Exp_{t}.yaml" for t in sorted(
        ["const-pose-recall", "const-pose-precision", "const-velocity-recall", "const-velocity-precision",
         "short-horizon"])]
    text = path.read_text()
    assert "\u00b1" in text and "--config " in text and "tracker eval" in text
    assert "the tracker's measurement covariance model" in text.lower()
    stored = json.loads((out / "experiments.json").read_text())[0]
    assert stored["test_scenes"] == [1, 2] and len(stored["per_seed"]) == 2
    cell = stored["table"]["const-pose (recall)"]
    vals = [s["const-pose-recall"]["recall"] for s in stored["per_seed"]]
    assert cell["recall"] == pytest.approx(np.mean(vals)) and cell["recall_std"] == pytest.approx(np.std(vals, ddof=1))
    header = " ".join(ln[2:] for ln in (out / "tuned/cosypose_Exp_const-pose-recall.yaml").read_text().splitlines()
                      if ln.startswith("# "))
    assert "tuning scenes [0]" in header and "measurement seed 3" in header and "rule recall-oriented" in header

    # the row from its written config, as a user would: tracker run --config, tracker eval on the scored scenes
    row_csv = tmp_path / "repro_Exp-test.csv"
    capsys.readouterr()
    assert main(["run", str(root), "--detections", str(csvs[0]), "--config",
                 str(out / "tuned/cosypose_Exp_const-pose-recall.yaml"), "--scenes", "1", "2",
                 "--out", str(row_csv)]) == 0
    (res,) = evaluate(root, [row_csv], EvalSettings(visib_min=0.05, scene_ids=(1, 2)))
    want = stored["per_seed"][0]["const-pose-recall"]
    assert want["recall"] > 0 and want["precision"] > 0
    assert (res.summary()["AR"], res.summary()["precision"]) == (want["recall"], want["precision"])  # exact
    assert main(["run", str(root), "--detections", str(csvs[0]), "--out", str(tmp_path / "x.csv")]) == 2
    assert "--preset" in capsys.readouterr().err

    # a rerun on the same inputs: every result reused and every output byte-identical
    files = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    logs.clear()
    run_experiments((root, csvs), None, out, workers=1, n_tune=1, ablation=False, video_dir=work,
                    commands=["python -m research (test)"], log=logs.append)
    assert sum("inputs unchanged, reusing" in ln for ln in logs) == 2  # tuning and the seeds' scores
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == files
    # and from scratch (no cache): the same tables and tuned configs (experiments.json names the work folder)
    run_experiments((root, csvs), None, out, workers=1, n_tune=1, ablation=False, video_dir=tmp_path / "work2",
                    commands=["python -m research (test)"], log=logs.append)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != "experiments.json"} == \
        {p: b for p, b in files.items() if p.name != "experiments.json"}


def test_profiles_get_rows_side_by_side_each_over_three_measurement_seeds(tmp_path):
    from research.experiments import run_experiments
    from synth.measure.profile import PROFILES_DIR

    root, _ = _tiny(tmp_path, seeds=())
    alt = tmp_path / "cosypose-alt.yaml"  # another estimator: a copy of the bundled profile with coarser noise
    alt.write_text((PROFILES_DIR / "cosypose.yaml").read_text().replace("method: cosypose", "method: cosyposealt")
                   .replace("scale: 0.7", "scale: 1.4"))
    out, meas = tmp_path / "results", tmp_path / "meas"
    path = run_experiments((root, []), None, out, workers=1, n_tune=1, ablation=False, video_dir=tmp_path / "work",
                           log=lambda *_: None, profiles=["cosypose", str(alt)], seeds=(0, 1, 2), measurements=meas)
    assert (meas / "cosypose_Exp-test.csv").is_file() and (meas / "seed2/cosyposealt_Exp-test.csv").is_file()
    stored = json.loads((out / "experiments.json").read_text())
    assert [r["estimator"] for r in stored] == ["cosypose", "cosypose-alt"]
    assert all(len(r["per_seed"]) == 3 and r["seeds"]["measurements"] == [0, 1, 2] for r in stored)
    # the second estimator tries the variants the first one's rule chose, with thresholds of its own
    # (per motion model: two models may both choose their unchanged variant)
    used = [(r["group"], json.dumps(r["change"])) for r in stored[0]["rows"] if r["group"] != "short-horizon"]
    tried = [(g, json.dumps(v["change"])) for g, vs in stored[1]["variants"].items() if g != "short-horizon"
             for v in vs]
    assert set(tried) == set(used) and len(tried) == len(set(tried))
    text = path.read_text()
    assert "| cosypose | const-pose (recall)" in text and "| cosypose-alt | const-pose (recall)" in text
    assert (out / "tuned/cosypose-alt_Exp_short-horizon.yaml").is_file()
    assert "synth measure" in text and "--seed 0" in text


def test_experiments_cli_refuses_to_score_on_tuning_scenes(tmp_path, capsys):
    from research.__main__ import main

    root, csvs = _tiny(tmp_path)
    code = main(["--static", str(root), "--static-detections", str(csvs[0]), "--tune-scenes", "1",
                 "--score-scenes", "0", "1", "--out", str(tmp_path / "res"), "--work", str(tmp_path / "w")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "tuning scenes" in err
    assert not (tmp_path / "res").exists() and not (tmp_path / "w").exists()
    code = main(["--static", str(root), "--static-detections", str(csvs[0]), "--seeds", "0", "1",
                 "--out", str(tmp_path / "res")])
    assert code == 2 and "--seeds" in capsys.readouterr().err and not (tmp_path / "res").exists()


def test_holdout_rows_flag_a_moved_figure_with_the_per_frame_shift():
    from research.holdout import holdout_markdown, holdout_rows

    res = {"dataset": "D", "estimator": "e", "per_frame_tune": {"recall": 0.55, "precision": 0.70},
           "rows": [{"label": "a", "tag": "a", "tuning": {"recall": 0.70, "precision": 0.90}},
                    {"label": "b", "tag": "b", "tuning": {"recall": 0.80, "precision": 0.72}}],
           "per_seed": [{"per-frame": {"recall": 0.50, "precision": 0.70},
                         "a": {"recall": 0.65, "precision": 0.91}, "b": {"recall": 0.60, "precision": 0.71}}]}
    a, b = holdout_rows(res)
    assert "recall -0.050" in a["flag"] and "gain over them holds" in a["flag"]  # per-frame moved as much
    assert "gain over them changes by -0.150" in b["flag"]
    assert "| a | 0.700 / 0.900 | 0.650 / 0.910 |" in "\n".join(holdout_markdown([res]))


def test_two_datasets_side_by_side_on_two_workers_give_the_serial_results(tmp_path):
    # with workers in other processes the datasets run in threads that share the engine: every table, tuned
    # config and figure the same as one dataset after the other in this process
    import shutil

    from posecore.engine import make_engine
    from research.experiments import run_experiments

    root, csvs = _tiny(tmp_path, scenes=2)
    other = tmp_path / "Dyn"
    shutil.copytree(root, other)
    outs = {}
    for mode in ("serial", "side-by-side"):
        out = tmp_path / mode
        logs: list[str] = []
        engine = make_engine("local", 2) if mode == "side-by-side" else None
        try:
            run_experiments((root, csvs), (other, csvs), out, workers=engine or 1, n_tune=1, ablation=False,
                            video_dir=tmp_path / f"work-{mode}", log=logs.append, out_dir_text="results")
        finally:
            if engine is not None:
                engine.close()
        tagged = [ln for ln in logs if ln.startswith(("[Exp] ", "[Dyn] "))]
        assert bool(tagged) == (mode == "side-by-side")  # interleaved lines say whose they are
        outs[mode] = {p.relative_to(out): p.read_bytes() for p in out.rglob("*")
                      if p.is_file() and p.name != "experiments.json" and p.suffix != ".png"}
    assert outs["serial"] == outs["side-by-side"]
    assert {p.name for p in outs["serial"] if p.parent.name == "tuned"} >= {
        "cosypose_Exp_const-pose-recall.yaml", "cosypose_Dyn_const-velocity-recall.yaml"}
