"""The experiment protocol: operating-point rule, Pareto front, re-thresholding stored runs, a tiny end to end."""

from pathlib import Path

import numpy as np

from bop.results import read_results
from tracker.config import load_preset
from tracker.experiments import (
    ExperimentSetup,
    OperatingPoint,
    TrackOutputs,
    apply_changes,
    choose,
    input_seeds,
    markdown_table,
    pareto_front,
    run_dataset_experiments,
    with_output,
    write_presets,
)


def test_operating_point_rule_is_the_papers():
    pts = [OperatingPoint(1, 1, 0.80, 0.60), OperatingPoint(2, 2, 0.70, 0.72), OperatingPoint(3, 3, 0.55, 0.90),
           OperatingPoint(4, 4, 0.40, 0.95)]
    ch = choose(pts, per_frame=(0.50, 0.70))
    assert ch["recall"].tau_t == 2  # highest recall with precision >= 0.70
    assert ch["precision"].tau_t == 3  # highest precision with recall >= 0.50
    assert [p.tau_t for p in pareto_front([*pts, OperatingPoint(5, 5, 0.5, 0.5)])] == [4, 3, 2, 1]


def _tiny_with_measurements(tmp_path: Path) -> tuple[Path, Path]:
    from synth.generate import generate_dataset
    from synth.measure import load_profile, measure_dataset
    from tests.synth.conftest import tiny_config

    root = tmp_path / "Exp"
    generate_dataset(tiny_config("name=Exp", "scenes=2", "scene.frames=8", "scene.objects.count=[3, 3]", "seed=7"),
                     root, progress=False)
    measure_dataset(root, load_profile("cosypose"), tmp_path / "meas", seed=3, progress=False)
    return root, tmp_path / "meas" / "cosypose_Exp-test.csv"


def test_rethresholding_a_stored_run_reproduces_the_trackers_output(tmp_path):
    from bop.models import read_models_info
    from tracker.offline import run_dataset

    root, csv = _tiny_with_measurements(tmp_path)
    cfg = with_output(load_preset("const-pose-recall"), 1e-4, 1e-2)
    out = tmp_path / "cp_Exp-test.csv"
    run_dataset(root, csv, cfg, out)
    direct = sorted((e.scene_id, e.im_id, e.obj_id, round(e.score, 9)) for e in read_results(out)[0])
    radius = {i: m.bounding_sphere_radius for i, m in read_models_info(root / "models/models_info.json").items()}
    again = TrackOutputs.from_h5(out.with_suffix(".h5")).estimates(1e-4, 1e-2, radius)
    assert direct == sorted((e.scene_id, e.im_id, e.obj_id, round(e.score, 9)) for e in again)
    assert len(again) > 0


def test_tiny_end_to_end_experiment_gives_a_table(tmp_path):
    root, csv = _tiny_with_measurements(tmp_path)
    setup = ExperimentSetup("Exp", root, csv, ("const-pose-recall",), load_preset("short-horizon"), n_tune=1)
    res = run_dataset_experiments(setup, tmp_path / "work", workers=1, log=lambda *_: None)
    assert set(res["table"]) == {"per-frame", "const-pose (recall)", "const-pose (precision)", "short-horizon"}
    for v in res["table"].values():
        assert 0.0 <= v["recall"] <= 1.0 and 0.0 <= v["precision"] <= 1.0
    assert res["tune_scenes"] == [0] and res["test_scenes"] == [1]
    assert len(res["sweeps"]["const-pose-recall"]) == 81
    assert np.isfinite(res["per_frame_tune"]["recall"])
    assert "| per-frame |" in markdown_table([res])
    assert input_seeds(setup) == {"dataset": 7, "measurements": 3}


def test_motion_variants_are_tuned_with_the_thresholds_and_written_into_presets(tmp_path):
    import shutil

    from tracker.config import PRESETS_DIR, load_config

    root, csv = _tiny_with_measurements(tmp_path)
    variants = ({}, {"motion": {"pose_noise_t": 1e-4, "pose_noise_r": 1e-3}, "association": {"gate_r_deg": 30.0}})
    setup = ExperimentSetup("Exp", root, csv, ("const-pose-recall",), load_preset("short-horizon"), n_tune=1,
                            variants={"const-pose-recall": variants}, fit_covariance=True)
    res = run_dataset_experiments(setup, tmp_path / "work", workers=1, log=lambda *_: None)
    pooled = [OperatingPoint(**p) for p in res["sweeps"]["const-pose-recall"]]
    n_var = len(res["variants"]["const-pose-recall"])  # 2, plus the chosen ones with the fitted covariance
    assert n_var in (3, 4) and len(pooled) == n_var * 81
    assert all("covariance" in v["change"] for v in res["variants"]["const-pose-recall"][2:])
    pf = (res["per_frame_tune"]["recall"], res["per_frame_tune"]["precision"])
    best = choose(pooled, pf)
    for kind in ("recall", "precision"):
        assert res["chosen"]["const-pose-recall"][kind] == best[kind].__dict__
        vi = res["chosen_variant"]["const-pose-recall"][kind]["index"]
        # the chosen point is one of that variant's own sweep points
        own = res["variants"]["const-pose-recall"][vi]["front"]
        assert any(abs(p["recall"] - best[kind].recall) < 1e-12 and abs(p["precision"] - best[kind].precision)
                   < 1e-12 for p in own) or best[kind] not in pareto_front(pooled)
    # presets: thresholds and the chosen variant written, only where both metrics reach per-frame
    pdir = tmp_path / "presets"
    pdir.mkdir()
    shutil.copy(PRESETS_DIR / "const-pose-recall.yaml", pdir / "cp.yaml")
    res["per_frame_tune"] = {"recall": 0.0, "precision": 0.0}
    res["chosen_variant"]["const-pose-recall"]["recall"] = {"index": 1, "change": variants[1], "label": "x"}
    written = write_presets(res, "const-pose-recall", {"recall": "cp"}, presets_dir=pdir)
    assert written == [pdir / "cp.yaml"]
    cfg = load_config(pdir / "cp.yaml")
    op = res["chosen"]["const-pose-recall"]["recall"]
    want = apply_changes(load_preset("const-pose-recall"), variants[1])
    assert cfg.motion == want.motion and cfg.association == want.association
    assert abs(cfg.output.tau_t / op["tau_t"] - 1) < 1e-3 and abs(cfg.output.tau_r / op["tau_r"] - 1) < 1e-3
    res["per_frame_tune"] = {"recall": 2.0, "precision": 2.0}  # unreachable: nothing written
    assert write_presets(res, "const-pose-recall", {"recall": "cp"}, presets_dir=pdir) == []


def test_run_experiments_writes_tables_figures_and_reuses_its_cache(tmp_path):
    from tracker.experiments import run_experiments

    root, csv = _tiny_with_measurements(tmp_path)
    logs: list[str] = []
    path = run_experiments((root, csv), None, tmp_path / "results", workers=1, n_tune=1, ablation=False,
                           video_dir=tmp_path / "work", commands=["tracker experiments (test)"], log=logs.append)
    text = path.read_text()
    for row in ("| per-frame |", "| const-pose (recall) |", "| const-velocity (precision) |", "| short-horizon |"):
        assert row in text
    assert "Exp (dataset seed 7, measurement seed 3)" in text
    assert (tmp_path / "results/figures/Exp_pr.png").stat().st_size > 0
    assert (tmp_path / "results/figures/Exp_figure1.png").stat().st_size > 0
    assert not any("reusing" in line for line in logs)
    logs.clear()
    assert run_experiments((root, csv), None, tmp_path / "results", workers=1, n_tune=1, ablation=False,
                           video_dir=tmp_path / "work", log=logs.append).read_text().count("| const-pose") == 2
    assert any("inputs unchanged, reusing" in line for line in logs)
