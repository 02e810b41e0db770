"""Tiny datasets for the estimators' tests: a generated static scene whose models folder keeps only the
candidates the estimator is to detect among."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

INTRINSICS = "scene.camera.intrinsics={width: 320, height: 240, fx: 307.1, fy: 307.1, cx: 163.1, cy: 119.4}"


def restrict_models(models_dir: Path, keep: Sequence[int]) -> None:
    """Leave only the ``keep`` models in a dataset's models folder (the candidates the estimator detects among)."""
    from posebop.models import read_models_info, write_models_info

    infos = read_models_info(models_dir / "models_info.json")
    for p in models_dir.iterdir():
        if p.suffix in (".ply", ".png") and int(p.stem.split("_")[1]) not in keep:
            p.unlink()
    write_models_info(models_dir / "models_info.json", {k: v for k, v in infos.items() if k in keep})


def tiny_static(out: Path, frames: int, ids: Sequence[int], candidates: Sequence[int]) -> Path:
    """One scene of ``frames`` frames at 320x240 showing the objects ``ids``, candidates ``candidates``."""
    from synth.bundled import bundled_config
    from synth.config import load_config
    from synth.generate import generate_dataset

    cfg = load_config(bundled_config("synth_hope_static"), [
        f"name={out.name}", "scenes=1", "seed=0", f"scene.frames={frames}", INTRINSICS,
        f"scene.objects.count=[{len(ids)}, {len(ids)}]", f"scene.objects.ids=[{', '.join(map(str, ids))}]"])
    generate_dataset(cfg, out, workers=1, progress=False)
    restrict_models(out / "models", candidates)
    return out
