"""``run_scenario``: the closed-loop runs of a scenario into one folder, written into a temporary sibling and
renamed when complete (nothing half-written). A run that goes unstable still writes what it recorded, marks the
summary ``stopped`` and then raises :class:`robot.loop.LoopStopped` (exit code 2 from the CLI)."""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from pathlib import Path

import yaml

from pandaloop.config import RobotRunConfig
from pandaloop.loop import LoopStopped, Record, build_scenario, run_variant
from pandaloop.outputs import (
    FrameComposer,
    metrics,
    plot_control,
    plot_errors,
    plot_jumps,
    summary_table,
    write_h5,
    write_summary,
)
from posecore.config import to_dict
from posecore.errors import UserError

Progress = Callable[[str, int, int], None]


def run_scenario(cfg: RobotRunConfig, out: Path, source: str = "<config>", progress: Progress | None = None,
                 overwrite: bool = False) -> dict:
    """Run ``cfg.variants`` and write ``out/``: ``run.h5``, ``summary.json``, ``summary.md``, ``errors.png``,
    ``control.png``, ``jumps.png`` and ``video_<variant>.mp4``. Returns the summary."""
    from poseview.video import Mp4Writer

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: is a file, not an output folder (nothing was replaced)")
    if out.exists() and not overwrite:
        raise UserError(f"{out}: exists (pass --overwrite to replace it)")
    sc = build_scenario(cfg, source)
    tmp = out.with_name(f".tmp-{out.name}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    records: dict[str, Record] = {}
    wall0 = time.perf_counter()
    try:
        for name in cfg.variants:
            report = (lambda d, n, _name=name: progress(_name, d, n)) if progress else None
            if cfg.video:
                with Mp4Writer(tmp / f"video_{name}.mp4", cfg.camera.fps) as writer:
                    records[name] = run_variant(sc, name, FrameComposer(sc, name, writer), report)
            else:
                records[name] = run_variant(sc, name, None, report)
        config_yaml = yaml.safe_dump(to_dict(cfg), sort_keys=False)
        write_h5(tmp / "run.h5", records, sc, config_yaml)
        summary = {"config": source, "seed": cfg.seed, "duration_s": cfg.duration,
                   "target": {"label": cfg.target.label, "obj_id": sc.target_id},
                   "wall_s_total": round(time.perf_counter() - wall0, 2),
                   "variants": {n: metrics(r, sc) for n, r in records.items()}}
        stopped = next(((n, r.stopped) for n, r in records.items() if r.stopped), None)
        summary["stopped"] = f"{stopped[0]}: {stopped[1]}" if stopped else None
        write_summary(tmp / "summary.json", summary)
        (tmp / "summary.md").write_text(summary_table(summary))
        plot_errors(tmp / "errors.png", records)
        plot_control(tmp / "control.png", records)
        plot_jumps(tmp / "jumps.png", records)
        (tmp / "config.yaml").write_text(config_yaml)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    if summary["stopped"]:
        raise LoopStopped(f"{source}: run stopped, {summary['stopped']}; the data recorded so far is in {out}")
    return summary
