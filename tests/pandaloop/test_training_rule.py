"""The rule that chooses the robot's tracker settings on the training seeds (scripts/robot_results.py)."""

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "robot_results.py"


@pytest.fixture(scope="module")
def rr():
    spec = importlib.util.spec_from_file_location("robot_results", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _fig(all_t: float, acc: float = 1.0, unsafe: int = 0, stop: int = 0) -> dict:
    return {"all_t": all_t, "acc_p99": acc, "unsafe": unsafe, "stop": stop}


def test_paired_ratio_not_absolute_error(rr):
    # seed 2 is hard for every reference: the absolute medians favour "b", the ratios to per-frame favour "a"
    base = [_fig(100), _fig(50), _fig(400)]
    a = [_fig(90), _fig(45), _fig(480)]
    b = [_fig(110), _fig(55), _fig(300)]
    assert rr.choose({"a": a, "b": b}, base) == "a"


def test_unsafe_jumps_and_extra_stops_exclude(rr):
    base = [_fig(100, stop=1), _fig(100), _fig(100)]
    fast = [_fig(50), _fig(50, unsafe=1), _fig(50)]  # best error, one unsafe jump
    stops = [_fig(60, stop=1), _fig(60, stop=1), _fig(60)]  # more stopped runs than per-frame
    safe = [_fig(90, stop=1), _fig(90), _fig(90)]
    assert rr.choose({"fast": fast, "stops": stops, "safe": safe}, base) == "safe"


def test_near_tie_goes_to_the_smoother(rr):
    base = [_fig(100), _fig(100), _fig(100)]
    rough = [_fig(90, acc=2.0)] * 3
    smooth = [_fig(91, acc=1.0)] * 3  # ratio 0.91 against 0.90: within 0.02
    assert rr.choose({"rough": rough, "smooth": smooth}, base) == "smooth"


def test_run_folders_differ_when_names_share_a_prefix(rr):
    name = "const pose (walk 1e-3 m^2/s, 1e-2 rad^2/s), hold 0.15 m, blend"
    assert rr._tag(name + " 0.1 s", ["a=1"]) != rr._tag(name + " 0.4 s", ["a=2"])
