"""Bad input to ``tracker run`` / ``tracker eval`` (and the CLI plumbing both CLIs share): every case exits 2 with
one line on stderr that names the file, line or option, shows no traceback, and writes nothing. Then the odd but
valid inputs that must be handled (a UTF-8 byte-order mark, partly bad rows, GT objects without a model).

The dataset is a real tiny one (MuJoCo render, 160x120, 3 frames) with a simulated estimator's CSV and sidecar,
made once per session; each case corrupts its own copy."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from posebop.errors import BopFormatError
from posebop.results import read_results
from posecore.errors import UserError
from tests.synth.conftest import tiny_config
from tracker.cli import main

PRESET = "const-pose-recall"
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def tiny_bop(tmp_path_factory) -> tuple[Path, Path]:
    """(dataset root, estimates CSV with its sidecar next to it)."""
    from synth.generate import generate_dataset
    from synth.measure import load_profile, measure_dataset

    root = tmp_path_factory.mktemp("bad_input")
    ds = root / "Tiny"
    generate_dataset(tiny_config(), ds, workers=1, progress=False)
    # a fixed profile: several cases count rows per image of this CSV, which the default profile's calibration moves
    rep = measure_dataset(ds, load_profile("cosypose-ar1"), root / "det", seed=0, progress=False)
    return ds, rep.csv


@dataclass
class Case:
    ds: Path  # a private copy of the dataset
    csv: Path  # a private copy of the estimates CSV, with its sidecar
    plain: Path  # the same CSV without a sidecar (n_px, t = im_id / fps and T_wc derived)
    out: Path  # where outputs would go (must stay unwritten)
    tmp: Path

    def run(self, *extra, detections: Path | None = None) -> list:
        return ["run", self.ds, "--detections", detections or self.csv, "--preset", PRESET, "--out", self.out,
                *extra]

    def eval(self, *extra, results: Path | None = None) -> list:
        return ["eval", self.ds, results or self.csv, "--metrics", "mssd", "--workers", "1",
                "--out", self.out.with_name("report.json"), *extra]

    def rows(self) -> tuple[str, list[str]]:
        header, *rows = self.csv.read_text().splitlines()
        return header, rows

    def write_csv(self, name: str, lines: list[str]) -> Path:
        """A new CSV (no sidecar) in its own folder."""
        path = self.tmp / "edited" / f"{name}_Tiny-test.csv"
        path.parent.mkdir(exist_ok=True)
        path.write_text("\n".join(lines) + "\n")
        return path


@pytest.fixture
def case(tiny_bop, tmp_path) -> Case:
    ds_src, csv_src = tiny_bop
    shutil.copytree(ds_src, tmp_path / "Tiny")
    shutil.copytree(csv_src.parent, tmp_path / "det")
    (tmp_path / "plain").mkdir()
    shutil.copy(csv_src, tmp_path / "plain" / csv_src.name)
    return Case(tmp_path / "Tiny", tmp_path / "det" / csv_src.name, tmp_path / "plain" / csv_src.name,
                tmp_path / "out" / "tracked_Tiny-test.csv", tmp_path)


def _edit_json(path: Path, change: Callable[[dict], None]) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def _scene_ids(rows: list[str], scene: str) -> list[str]:
    return [scene + r[r.index(","):] for r in rows]


def _im_ids(rows: list[str], im: str) -> list[str]:
    return [",".join([r.split(",")[0], im, *r.split(",")[2:]]) for r in rows]


def _binary(c: Case) -> Path:
    path = c.tmp / "edited" / "png_Tiny-test.csv"
    path.parent.mkdir(exist_ok=True)
    shutil.copy(c.ds / "test" / "000000" / "rgb" / "000000.png", path)
    return path


def _file_at_out(c: Case) -> list:
    (c.tmp / "out").write_text("a regular file where --out needs a folder\n")
    return c.run()


def _after(_change: object, argv: list, expected: list[str]) -> tuple[list, list[str]]:
    """``(argv, expected)``; the first argument is the change made to the case's files (evaluated first)."""
    return argv, expected


def _empty_folder(c: Case) -> Path:
    (c.tmp / "nocsv").mkdir()
    (c.tmp / "nocsv" / "notes.txt").write_text("no results here\n")
    return c.tmp / "nocsv"


# name -> (argv from a Case, substrings the one line must contain)
CASES: dict[str, Callable[[Case], tuple[list, list[str]]]] = {
    # dataset files
    "missing-scene_camera": lambda c: _after((c.ds / "test/000000/scene_camera.json").unlink(), c.run(),
                                             ["000000/scene_camera.json", "missing"]),
    "camera-without-fx": lambda c: _after(_edit_json(c.ds / "camera.json", lambda d: d.pop("fx")), c.run(),
                                          ["camera.json", "'fx'"]),
    "camera-fx-nan": lambda c: _after(_edit_json(c.ds / "camera.json", lambda d: d.update(fx=float("nan"))),
                                      c.run(detections=c.plain), ["camera.json", "finite"]),
    "camera-json-binary": lambda c: _after(shutil.copy(c.ds / "test/000000/rgb/000000.png", c.ds / "camera.json"),
                                           c.run(), ["camera.json", "UTF-8"]),
    "models_info-not-json": lambda c: _after((c.ds / "models/models_info.json").write_text('{"1": {"diameter": 1,'),
                                             c.run(), ["models_info.json", "line 1", "not valid JSON"]),
    "scene_camera-not-json": lambda c: _after((c.ds / "test/000000/scene_camera.json").write_text("{\n\n  oops\n"),
                                              c.run(), ["scene_camera.json", "line 3"]),
    "dataset-folder-missing": lambda c: (c.run()[:1] + [c.tmp / "NoSuch"] + c.run()[2:],
                                         ["NoSuch", "dataset folder is missing"]),
    "dataset-without-scenes": lambda c: _after(shutil.rmtree(c.ds / "test" / "000000"), c.run(),
                                               ["Tiny/test", "no scene folders"]),
    "scenes-99": lambda c: (c.run("--scenes", "99"), ["Tiny/test", "no scene 99"]),
    "scenes-empty": lambda c: (c.run("--scenes"), ["--scenes", "at least one"]),
    "scenes-negative": lambda c: (c.run("--scenes", "-1"), ["--scenes", ">= 0"]),
    # the results file
    "csv-missing": lambda c: (c.run(detections=c.tmp / "nope_Tiny-test.csv"), ["nope_Tiny-test.csv", "missing"]),
    "csv-header-reordered": lambda c: (c.run(detections=c.write_csv(
        "reordered", ["scene_id,im_id,obj_id,R,score,t,time", *c.rows()[1]])),
        ["reordered_Tiny-test.csv: line 1", "in this order"]),
    "csv-header-wrong": lambda c: (c.run(detections=c.write_csv("wrong", ["scene,image,object", *c.rows()[1]])),
                                   ["wrong_Tiny-test.csv: line 1", "header must be"]),
    "csv-empty-file": lambda c: (c.run(detections=c.write_csv("empty", [])),
                                 ["empty_Tiny-test.csv: line 1", "an empty line"]),
    "csv-binary-run": lambda c: (c.run(detections=_binary(c)), ["png_Tiny-test.csv: line 1", "not UTF-8"]),
    "csv-binary-eval": lambda c: (c.eval(results=_binary(c)), ["png_Tiny-test.csv: line 1", "not UTF-8"]),
    "csv-header-only": lambda c: (c.run(detections=c.write_csv("hdr", [c.rows()[0]])),
                                  ["hdr_Tiny-test.csv", "no estimates"]),
    "csv-all-rows-unknown-scene": lambda c: (c.run(detections=c.write_csv("s9", [c.rows()[0],
                                                                              *_scene_ids(c.rows()[1], "9")])),
                                             ["s9_Tiny-test.csv", "none of the", "unknown scene_id 9", "lines 2, 3"]),
    "csv-all-rows-unknown-image": lambda c: (c.run(detections=c.write_csv("i77", [c.rows()[0],
                                                                               *_im_ids(c.rows()[1], "77")])),
                                             ["i77_Tiny-test.csv", "unknown im_id 77 in scene 0", "lines 2, 3"]),
    "csv-all-rows-unknown-object": lambda c: (c.run(detections=c.write_csv(
        "o99", [c.rows()[0], *(",".join([*r.split(",")[:2], "99", *r.split(",")[3:]]) for r in c.rows()[1])])),
        ["o99_Tiny-test.csv", "unknown obj_id 99", "models_info.json"]),
    "csv-all-rows-malformed": lambda c: (c.run(detections=c.write_csv("bad", [c.rows()[0], "0,0,1", "a,b,c,d,e,f,g"])),
                                         ["bad_Tiny-test.csv", "none of the 2 rows", "line 2", "line 3"]),
    "detections-folder-without-csv": lambda c: (c.run(detections=_empty_folder(c)), ["nocsv", "no *.csv"]),
    "csv-rows-bad-for-several-reasons": lambda c: (c.run(detections=c.write_csv(
        "mixed", [c.rows()[0], *_scene_ids(c.rows()[1][:2], "5"), "0,0,1,x,y,z,w"])),
        ["mixed_Tiny-test.csv", "unknown scene_id 5", "not a number"]),
    # options
    "fps-zero": lambda c: (c.run("--fps", "0", detections=c.plain), ["--fps", "> 0"]),
    "fps-negative": lambda c: (c.run("--fps", "-30"), ["--fps", "> 0"]),
    "fps-nan": lambda c: (c.run("--fps", "nan"), ["--fps", "finite"]),
    "fps-inf": lambda c: (c.run("--fps", "inf", detections=c.plain), ["--fps", "finite"]),
    "out-under-a-regular-file": lambda c: (_file_at_out(c), ["--out", "is a file, not a folder"]),
    "out-is-a-folder": lambda c: _after((c.tmp / "out" / "tracked_Tiny-test.csv").mkdir(parents=True), c.run(),
                                        ["--out", "is a folder"]),
    "config-missing": lambda c: (c.run("--config", c.tmp / "nope.yaml"), ["nope.yaml", "missing"]),
    "preset-unknown": lambda c: (c.run()[:5] + ["nosuch"] + c.run()[6:], ["unknown preset 'nosuch'"]),
    "replay-predict-hz-zero": lambda c: (["replay", *c.run()[1:6], "--predict-hz", "0"], ["--predict-hz"]),
    "replay-speed-negative": lambda c: (["replay", *c.run()[1:6], "--speed", "-2"], ["--speed"]),
    "fit-covariance-gate-zero": lambda c: (["fit-covariance", c.ds, c.csv, "--out", c.out.with_suffix(".yaml"),
                                            "--gate", "0"], ["--gate"]),
    # tracker eval
    "eval-visib-min-2": lambda c: (c.eval("--visib-min", "2"), ["--visib-min", "[0, 1]"]),
    "eval-visib-min-negative": lambda c: (c.eval("--visib-min", "-0.1"), ["--visib-min"]),
    "eval-workers-zero": lambda c: (c.eval("--workers", "0"), ["--workers", ">= 1"]),
    "eval-scenes-not-ids": lambda c: (c.eval("--scenes", "0,x"), ["--scenes", "'0,x'"]),
    "eval-metric-unknown": lambda c: (c.eval()[:4] + ["vsd,foo"] + c.eval()[5:], ["--metrics", "foo"]),
    "eval-dataset-missing": lambda c: (c.eval()[:1] + [c.tmp / "NoSuch"] + c.eval()[2:], ["NoSuch"]),
    "eval-scenes-99": lambda c: (c.eval("--scenes", "99"), ["no scene 99"]),
    "eval-header-reordered": lambda c: (c.eval(results=c.write_csv(
        "reord", ["im_id,scene_id,obj_id,score,R,t,time", *c.rows()[1]])), ["reord_Tiny-test.csv: line 1"]),
    "eval-out-under-a-regular-file": lambda c: _after(_file_at_out(c), c.eval(), ["--out", "is a file"]),
    "eval-missing-scene_gt_info": lambda c: _after((c.ds / "test/000000/scene_gt_info.json").unlink(), c.eval(),
                                                   ["000000/scene_gt_info.json", "missing"]),
}


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(root.rglob("*"))}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_exits_2_with_one_line_and_writes_nothing(name, case, capsys):
    argv, expected = CASES[name](case)
    capsys.readouterr()
    before = _snapshot(case.tmp)
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tracker: "), err
    for text in expected:
        assert text in lines[0], (text, lines[0])
    assert _snapshot(case.tmp) == before  # nothing written, not even a temporary file


def test_verbose_adds_the_traceback_before_the_line(case, capsys):
    assert main(["-v", *map(str, case.run("--fps", "0"))]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "UserError" in err and err.strip().splitlines()[-1].startswith("tracker: --fps")
    assert main([*map(str, case.run("--fps", "0")), "-v"]) == 2  # after the subcommand too
    assert "Traceback" in capsys.readouterr().err


def test_real_entry_points_exit_2_with_one_line(case):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for args, name in ((["-m", "tracker", *case.run("--fps", "0", detections=case.plain)], "--fps"),
                       (["-m", "poseeval", *case.eval(results=_binary(case))], "png_Tiny-test.csv: line 1")):
        proc = subprocess.run([sys.executable, *map(str, args)], env=env, cwd=ROOT, capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.strip().splitlines() == [proc.stderr.strip()] and name in proc.stderr
        assert "Traceback" not in proc.stderr
    assert not (case.tmp / "out").exists()


def test_synth_cli_reports_user_errors_the_same_way(tiny_bop, tmp_path, capsys):
    from synth.cli import main as synth_main

    assert synth_main(["generate", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [err.strip()] and err.startswith("synth: ") and "nope.yaml" in err
    assert synth_main(["generate", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o"), "-v"]) == 2
    assert "Traceback" in capsys.readouterr().err and not (tmp_path / "o").exists()
    for option in (["--every", "0"], ["--every", "-3"], ["--workers", "0"]):  # was a ZeroDivisionError / accepted
        assert synth_main(["validate", str(tiny_bop[0]), "--quiet", *option]) == 2
        err = capsys.readouterr().err
        assert err.strip().splitlines() == [f"synth: {option[0]}: must be an integer >= 1, got {option[1]}"]


def test_every_user_error_type_is_one_type():
    from posecore.errors import ConfigError
    from poseeval.dataset import DatasetError
    from synth.measure.profile import ConfigError as ProfileConfigError
    from tracker.config import ConfigError as TrackerConfigError

    assert TrackerConfigError is ConfigError and ProfileConfigError is ConfigError  # one class, re-exported
    for cls in (BopFormatError, DatasetError, ConfigError):
        assert issubclass(cls, UserError) and issubclass(cls, ValueError)


def _tracked(out: Path) -> list[tuple]:
    rows, _ = read_results(out)
    return [(r.scene_id, r.im_id, r.obj_id, round(r.score, 9), np.round(r.T_co, 9).tobytes()) for r in rows]


def test_a_byte_order_mark_is_accepted_transparently(case, capsys):
    bom = case.tmp / "bom" / case.csv.name
    bom.parent.mkdir()
    bom.write_bytes(b"\xef\xbb\xbf" + case.plain.read_bytes())
    ref = case.tmp / "ref" / "tracked_Tiny-test.csv"
    # output thresholds that let 3-frame tracks through, so that there is output to compare
    loose = case.tmp / "loose.yaml"
    loose.write_text("output: {tau_t: 1.0, tau_r: 1.0}\n")
    run = case.run(detections=case.plain)
    assert main([str(a) for a in run[:-1] + [ref, "--config", loose]]) == 0
    assert main([str(a) for a in case.run("--config", loose, detections=bom)]) == 0
    assert _tracked(case.out) == _tracked(ref) and _tracked(ref)
    assert read_results(bom)[1].skipped == 0


def test_partly_bad_rows_are_reported_by_reason_with_line_numbers(case, capsys, caplog):
    header, rows = case.rows()
    lines = [header, *rows, *_scene_ids(rows[:2], "9"), *_im_ids(rows[:1], "77"), "0,0,1,0.5"]
    csv = case.write_csv("partly", lines)
    n = len(rows)
    with caplog.at_level("WARNING", logger="tracker"):
        assert main([str(a) for a in case.run(detections=csv)]) == 0
    log = caplog.text
    assert f"partly_Tiny-test.csv: skipped 4 of {n + 4} rows" in log
    assert f"unknown scene_id 9: 2 rows (lines {n + 2}, {n + 3})" in log
    assert f"unknown im_id 77 in scene 0: 1 row (line {n + 4})" in log
    assert f"expected 7 columns, got 4: 1 row (line {n + 5})" in log
    assert f"input: {n + 4} rows, {n} used, 4 skipped" in capsys.readouterr().out
    assert case.out.is_file() and case.out.with_suffix(".h5").is_file()
    assert not case.out.with_suffix(".h5.tmp").exists()


def test_eval_leaves_out_targets_of_objects_without_a_model_with_a_warning(case, caplog):
    from poseeval.scoring import EvalSettings, evaluate

    settings = EvalSettings(metrics=("mssd",))
    full = evaluate(case.ds, [case.csv], settings)[0]
    per_obj = full.summary()["per_object"]
    gone = min(per_obj)  # an object of the scene: its model entry is removed below
    _edit_json(case.ds / "models" / "models_info.json", lambda d: d.pop(str(gone)))
    with caplog.at_level("WARNING", logger="poseeval"):
        part = evaluate(case.ds, [case.csv], settings)[0]
    dropped = per_obj[gone]["targets"]
    assert dropped > 0 and part.counts["targets_without_model"] == dropped
    assert f"no model for obj_id {gone}: {dropped} GT target" in caplog.text
    s = part.summary()
    assert s["targets"] == full.summary()["targets"] - dropped and gone not in s["per_object"]
    for obj, rates in s["per_object"].items():  # the other objects score as before
        assert rates["AR"] == pytest.approx(per_obj[obj]["AR"])


def test_api_refuses_out_of_range_settings():
    from poseeval.scoring import EvalSettings
    from tracker.measurements import read_measurements

    with pytest.raises(UserError, match="visib_min"):
        EvalSettings(visib_min=2.0)
    with pytest.raises(UserError, match="fps"):
        read_measurements(Path("unused"), Path("unused.csv"), fps=0.0)
