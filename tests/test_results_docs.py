"""The numbers the README and the comparison page quote from results/experiments.json must be the committed
results' (a rerun of make experiments that moves them leaves these pages stale otherwise)."""

import json
import re
import shlex
from pathlib import Path

from research import profile_comparison

ROOT = Path(__file__).resolve().parents[1]
# the README's row labels -> the methods of experiments.json's tables
README_ROWS = {
    "per-frame (simulated CosyPose)": "per-frame",
    "constant pose, recall-oriented": "const-pose (recall)",
    "constant pose, precision-oriented": "const-pose (precision)",
    "constant velocity, recall-oriented": "const-velocity (recall)",
    "constant velocity, precision-oriented": "const-velocity (precision)",
    "short horizon (3 frames)": "short-horizon",
}


def _tables(path: Path, estimator: str = "cosypose") -> dict[str, dict]:
    return {s["dataset"]: s["table"] for s in json.loads(path.read_text()) if s["estimator"] == estimator}


def _cell(row: dict | None) -> str:
    if row is None:
        return "-"
    return f"{row['recall']:.3f} +- {row['recall_std']:.3f} / {row['precision']:.3f} +- {row['precision_std']:.3f}"


def readme_results_rows(readme: str) -> dict[str, list[str]]:
    """The rows of the README's results table (section "Results so far"): label -> its two cells."""
    section = readme.split("## Results so far", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0] in README_ROWS:
            rows[cells[0]] = cells[1:]
    return rows


def test_readme_results_table_is_the_committed_experiments():
    tables = _tables(ROOT / "results" / "experiments.json")
    rows = readme_results_rows((ROOT / "README.md").read_text())
    assert set(rows) == set(README_ROWS), "README's results table lost or gained a row"
    for label, method in README_ROWS.items():
        want = [_cell(tables[ds].get(method)) for ds in ("SynthHOPEStatic", "SynthHOPEDynamic")]
        assert rows[label] == want, f"README row '{label}' is stale: results/experiments.json gives {want}"


def test_readme_dynamic_gains_are_the_committed_experiments():
    t = _tables(ROOT / "results" / "experiments.json")["SynthHOPEDynamic"]
    recall_gain = t["const-velocity (recall)"]["recall"] - t["per-frame"]["recall"]
    precision_gain = t["const-velocity (precision)"]["precision"] - t["per-frame"]["precision"]
    readme = (ROOT / "README.md").read_text()
    assert f"recall (+{recall_gain:.2f} at the per-frame precision)" in readme
    assert f"precision (+{precision_gain:.2f} at the per-frame recall)" in readme


def test_the_check_sees_a_stale_cell():
    readme = (ROOT / "README.md").read_text()
    rows = readme_results_rows(readme)
    label = "short horizon (3 frames)"
    stale = readme.replace(f"| {label} | {rows[label][0]} |", f"| {label} | 0.000 +- 0.000 / 0.000 +- 0.000 |")
    assert readme_results_rows(stale)[label][0] != rows[label][0]


def test_profile_comparison_page_is_what_its_command_prints(capsys):
    text = (ROOT / "results" / "profile_comparison.md").read_text()
    cmd = re.search(r"`python -m research\.profile_comparison ([^`]+)`", text)
    assert cmd, "results/profile_comparison.md names no profile_comparison command"
    assert profile_comparison.main(shlex.split(cmd.group(1))) == 0
    table = capsys.readouterr().out.strip()
    assert table.count("\n") >= 10 and table in text, "results/profile_comparison.md is stale: rerun its command"


def test_profile_comparison_names_a_missing_estimator(tmp_path, capsys):
    new = ROOT / "results" / "experiments.json"
    assert profile_comparison.main([str(new), str(new), "--old-estimator", "no-such-profile"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no setup of estimator 'no-such-profile'" in err and "\n" not in err
