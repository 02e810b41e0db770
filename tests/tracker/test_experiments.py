"""The experiment protocol: operating-point rule, Pareto front, re-thresholding stored runs, a tiny end to end."""

from pathlib import Path

import numpy as np

from bop.results import read_results
from tracker.config import load_preset
from tracker.experiments import (
    ExperimentSetup,
    OperatingPoint,
    TrackOutputs,
    choose,
    markdown_table,
    pareto_front,
    run_dataset_experiments,
    with_output,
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
    generate_dataset(tiny_config("name=Exp", "scenes=2", "scene.frames=8", "scene.objects.count=[3, 3]"), root,
                     progress=False)
    measure_dataset(root, load_profile("cosypose"), tmp_path / "meas", seed=0, progress=False)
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
