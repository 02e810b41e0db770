"""docs/config.md is generated from the config models and must be up to date."""

import dataclasses
import importlib.util
from pathlib import Path

from synth.config import DatasetConfig
from tracker.config import TrackerConfig

# scripts/ is not a package: the generator is loaded from its file
_SPEC = importlib.util.spec_from_file_location(
    "config_docs", Path(__file__).resolve().parents[1] / "scripts" / "config_docs.py")
config_docs = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(config_docs)
DOCS_PATH, main, render = config_docs.DOCS_PATH, config_docs.main, config_docs.text


def test_committed_config_docs_are_up_to_date():
    assert DOCS_PATH.read_text() == render(), "docs/config.md is stale: run python scripts/config_docs.py"


def test_docs_have_a_row_per_key_with_its_default_and_bounds():
    text = render()
    for cls in (DatasetConfig, TrackerConfig):
        for f in dataclasses.fields(cls):
            assert f"| `{f.name}` |" in text
    assert "| `horizon` | integer | `30` | >= 1 |" in text
    assert "| `fps` | number | `30.0` | [0.1, 1000] |" in text


def test_check_flags_a_stale_file_and_accepts_a_current_one(tmp_path):
    out = tmp_path / "config.md"
    out.write_text("# stale\n")
    assert main(["--out", str(out), "--check"]) == 1
    assert main(["--out", str(out)]) == 0
    assert main(["--out", str(out), "--check"]) == 0
