"""Files of a run besides its tables: the tuned configurations (YAML through ``tracker.config.config_yaml``,
with a header saying where the values came from), the check of the shipped presets that copy them, and the
JSON conversion of results."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from research.protocol import SHORT, ExperimentSetup, config_dict, row_config
from tracker.config import TrackerConfig, config_yaml, load_preset, preset_names

# The shipped presets that are copies of tuned rows (``results/tuned/{file}.yaml``), copied by hand after a run:
# results never feed back into the package by themselves.
SHIPPED_TUNED = {
    "const-pose-recall": "cosypose_SynthHOPEStatic_const-pose-recall",
    "const-pose-precision": "cosypose_SynthHOPEStatic_const-pose-precision",
    "const-velocity-recall": "cosypose_SynthHOPEDynamic_const-velocity-recall",
    "const-velocity-precision": "cosypose_SynthHOPEDynamic_const-velocity-precision",
    "short-horizon": "cosypose_SynthHOPEStatic_short-horizon",
}


# ------------------------------------------------------------------------------------------ tuned configs
def tuned_path(out_dir: Path, setup_tag: str, row_tag: str) -> Path:
    return Path(out_dir) / "tuned" / f"{setup_tag}_{row_tag}.yaml"


def _tuned_header(setup: ExperimentSetup, tuning: dict, row: dict, seeds: dict) -> list[str]:
    pf = tuning["per_frame_tune"]
    rule = ("the highest recall with precision >= the per-frame precision" if row["kind"] == "recall"
            else "the highest precision with recall >= the per-frame recall")
    base = f"authors-{setup.main_model if row['group'] == SHORT else row['group']}-recall"
    window = (" Window: 3 states, older ones forgotten (not marginalised), a track unseen for 0.1 s dropped "
              "(research.protocol.SHORT_HORIZON)." if row["group"] == SHORT else "")
    outcome = "met" if row["met"] else f"NOT MET ({row['fallback']})"
    c = row["config"]["output"]
    return [
        f"{row['label']}, tuned on {setup.name} with {setup.estimator} estimates (python -m research).",
        f"Source: `python -m research` (make experiments) on {setup.name} (dataset seed {seeds['dataset']}) with "
        f"{setup.estimator} estimates (measurement seed {setup.seeds[0]}, {setup.detections[0].name}), tuning scenes "
        f"{tuning['tune_scenes']} (per-frame recall {pf['recall']:.4f}, precision {pf['precision']:.4f} there); "
        f"rule {row['kind']}-oriented ({rule}): {outcome}.{window} Values: preset {base} with motion variant "
        f"[{row['variant_label']}] and the sweep's thresholds tau_t {c['tau_t']:.3g} m^3, tau_r {c['tau_r']:.3g} "
        f"rad^3, output from measurement {max(c.get('min_meas', 0), 1)} on (tuning recall "
        f"{row['tuning']['recall']:.4f}, precision {row['tuning']['precision']:.4f}). Scored on "
        f"scenes {tuning['test_scenes']}: results/experiments.md.",
        "Use: tracker run DATASET --detections CSV --config THIS_FILE --out OUT.csv",
    ]


def write_tuned(setup: ExperimentSetup, tuning: dict, out_dir: Path, seeds: dict, out_dir_text: str | None = None
                ) -> list[Path]:
    """``out_dir/tuned/{estimator}_{dataset}_{row}.yaml`` for every row: the full config with a header saying
    where its values came from (no date: a rerun on the same inputs writes the same bytes)."""
    shipped = {v: k for k, v in SHIPPED_TUNED.items()}
    paths = []
    for row in tuning["rows"]:
        p = tuned_path(out_dir, setup.tag, row["tag"])
        header = _tuned_header(setup, tuning, row, seeds)
        where = f"File: {Path(out_dir_text or out_dir) / 'tuned' / p.name}"
        if p.stem in shipped:
            where += f"; the shipped preset {shipped[p.stem]} is a copy of it (copied by hand after a run)."
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(config_yaml(row_config(row), [*header[:-1], where, header[-1]]))
        paths.append(p)
    return paths


def stale_presets(tuned: Sequence[Path]) -> list[tuple[str, Path]]:
    """Shipped presets (``SHIPPED_TUNED``) whose row is among the ``tuned`` files but that hold another config:
    (preset, file) pairs to copy by hand."""
    from tracker.config import load_config

    by_name = {Path(p).stem: Path(p) for p in tuned}
    return [(name, by_name[src]) for name, src in SHIPPED_TUNED.items()
            if src in by_name and config_dict(load_preset(name)) != config_dict(load_config(by_name[src]))]


def shipped_preset_for(cfg: TrackerConfig) -> str | None:
    """The shipped preset whose config equals ``cfg`` (names aside), if any."""
    want = config_dict(cfg)
    for name in preset_names():
        if config_dict(load_preset(name)) == want:
            return name
    return None


def jsonable(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, float) and not math.isfinite(x):
        return None
    raise TypeError(type(x))
