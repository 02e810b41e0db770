"""Track stability: what a robot controller feels of a tracker's output, per object and pooled.

For every ground-truth instance, over the frames where it is visible (``visib_fract >= visib_min``; frames where
it is hidden count neither as on nor as off), the valid outputs of its label are matched to it one-to-one (nearest
first, centre distance below ``max_t``; no rotation test, so a symmetric flip still counts as the same instance):

- **covered**: fraction of its visible frames with a matched valid output;
- **onsets**: off -> on changes of "has a matched valid output" (the first appearance is one onset); every onset
  after the first is a *re-onset* (flicker: the output turned off and on again), given per 100 visible frames;
- **id changes**: the track id of the matched valid output differs from the previous matched frame's (tracker runs
  only: per-frame estimates have no ids), per 100 visible frames;
- **false**: valid outputs matched to no instance, per 100 frames; **close**: matched outputs within ``close_t``
  and ``close_deg`` of the instance (a rough accuracy, no symmetries);
- per speed bin (the instance's ground-truth linear / angular speed in the world, finite differences): the same
  counts attributed to the frame they occur in.

Track runs are read from the HDF5 that ``tracker run`` writes next to its CSV (per track: ``im_id``, ``T_wo``,
``valid``; the camera's ``T_wc``); per-frame estimates from a BOP results CSV (every row is an output).

    python -m research.stability DATASET --tracks RUN.h5 [RUN2.h5 ...] --scenes 3 4 5 6 7 8 9 [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from posebop.formats.tracks import iter_scenes
from posebop.layout import DEFAULT_FPS, DatasetLayout
from posebop.results import read_results
from posebop.scene import read_scene_camera, read_scene_gt, read_scene_gt_info
from posecore.errors import UserError
from posecore.geometry import invert, relative_rotation_angle

NO_ID = -1  # the id of an output without one (per-frame estimates)
LINEAR_BINS = (0.0, 0.05, 0.1, 0.2, math.inf)  # m/s
ANGULAR_BINS = (0.0, 0.25, 0.5, 1.0, math.inf)  # rad/s


# ------------------------------------------------------------------------------------------ the counts
@dataclass
class Counts:
    """Stability counts of one instance, object, speed bin or pool (sums, so that they pool by addition)."""

    frames: int = 0  # visible frames of the instance(s)
    covered: int = 0  # ... with a matched valid output
    onsets: int = 0  # off -> on changes (the first appearance included)
    reonsets: int = 0  # onsets after an instance's first: flicker
    id_changes: int = 0  # the matched valid track's id changed
    close: int = 0  # matched outputs within the closeness bounds
    instances: int = 0

    def add(self, other: Counts) -> None:
        for k, v in asdict(other).items():
            setattr(self, k, getattr(self, k) + v)

    def rates(self) -> dict[str, float]:
        """covered fraction, re-onsets and id changes per 100 visible frames, close fraction of matched."""
        f = max(self.frames, 1)
        return {"covered": self.covered / f, "reonsets_per_100": 100.0 * self.reonsets / f,
                "id_changes_per_100": 100.0 * self.id_changes / f,
                "close": self.close / self.covered if self.covered else math.nan}


def frame_events(track_ids: Sequence[int | None]) -> list[Counts]:
    """The events of each of one instance's visible frames, in order, from the id of its matched valid output
    there (None: no valid output matched; ``NO_ID``: matched, an output without an id). Pure: the hand-checkable
    core; :func:`sequence_counts` sums them."""
    events = []
    prev_on = False
    seen_on = False
    last_id: int | None = None
    for tid in track_ids:
        ev = Counts(frames=1)
        if tid is not None:
            ev.covered = 1
            if not prev_on:
                ev.onsets = 1
                ev.reonsets = int(seen_on)
            if last_id is not None and NO_ID not in (tid, last_id) and tid != last_id:
                ev.id_changes = 1
            last_id = tid
            seen_on = True
        prev_on = tid is not None
        events.append(ev)
    return events


def sequence_counts(track_ids: Sequence[int | None]) -> Counts:
    """Counts of one instance over its visible frames (see :func:`frame_events`)."""
    total = Counts(instances=1)
    for ev in frame_events(track_ids):
        total.add(ev)
    return total


# ---------------------------------------------------------------------------------------------- inputs
@dataclass
class Output:
    """One valid output in one frame: world pose (4x4, m) and the track id (``NO_ID`` for per-frame rows)."""

    obj_id: int
    T_wo: np.ndarray
    track_id: int = NO_ID


@dataclass
class SceneGt:
    """One scene's ground truth: per image the instances' world poses, labels and visibility (gt index order =
    instance, constant over the scene as the generator writes it)."""

    T_wo: dict[int, list[np.ndarray]] = field(default_factory=dict)
    obj_id: dict[int, list[int]] = field(default_factory=dict)
    visib: dict[int, list[float]] = field(default_factory=dict)


def read_scene(layout: DatasetLayout, scene_id: int) -> SceneGt:
    sdir = layout.scene_dir(scene_id)
    gt = read_scene_gt(sdir / "scene_gt.json")
    cams = read_scene_camera(sdir / "scene_camera.json")
    info = read_scene_gt_info(sdir / "scene_gt_info.json")
    out = SceneGt()
    for im, insts in sorted(gt.items()):
        if cams[im].T_cw is None:
            raise UserError(f"{sdir / 'scene_camera.json'}: image {im}: no cam_R_w2c / cam_t_w2c (world poses "
                            "are needed to follow instances)")
        T_wc = invert(cams[im].T_cw)
        out.T_wo[im] = [T_wc @ g.T_co for g in insts]
        out.obj_id[im] = [g.obj_id for g in insts]
        out.visib[im] = [i.visib_fract for i in info[im]]
    return out


def read_track_outputs(path: Path, scene_ids: Sequence[int]) -> dict[int, dict[int, list[Output]]]:
    """scene -> image -> valid outputs of a ``tracker run`` HDF5 (its ``valid`` flags, as written to the CSV)."""
    scenes = {scene.scene_id: scene for scene in iter_scenes(path, scene_ids)}
    out: dict[int, dict[int, list[Output]]] = {}
    for sid in scene_ids:
        if sid not in scenes:
            raise UserError(f"{path}: no scene {sid} (tracked scenes: {sorted(scenes)})")
        per_im = out.setdefault(sid, {})
        for tr in scenes[sid].tracks.values():
            for im, T, ok in zip(tr.im_id, tr.T_wo, tr.valid, strict=True):
                if ok:
                    per_im.setdefault(int(im), []).append(Output(tr.obj_id, T, tr.track_id))
    return out


def read_csv_outputs(path: Path, layout: DatasetLayout, scene_ids: Sequence[int]) -> dict[int, dict[int, list]]:
    """scene -> image -> outputs of a BOP results CSV (every row; world poses from ``scene_camera.json``)."""
    rows, _ = read_results(path, strict=False)
    out: dict[int, dict[int, list[Output]]] = {sid: {} for sid in scene_ids}
    cams = {sid: read_scene_camera(layout.scene_dir(sid) / "scene_camera.json") for sid in scene_ids}
    for e in rows:
        if e.scene_id in out:
            T_cw = cams[e.scene_id][e.im_id].T_cw
            out[e.scene_id].setdefault(e.im_id, []).append(Output(e.obj_id, invert(T_cw) @ e.T_co))
    return out


# ------------------------------------------------------------------------------------------- the report
@dataclass(frozen=True)
class StabilitySettings:
    visib_min: float = 0.05
    max_t: float = 0.05  # m: a valid output farther from every instance of its label is a false output
    close_t: float = 0.02  # m
    close_deg: float = 15.0
    fps: float = DEFAULT_FPS  # the ground truth's frame rate: speeds are finite differences times fps


def _rotation_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return math.degrees(relative_rotation_angle(Ra, Rb))


def _speed_bin(v: float, edges: Sequence[float]) -> int:
    return int(np.searchsorted(edges, v, side="right") - 1)


def scene_stability(gt: SceneGt, outputs: dict[int, list[Output]], s: StabilitySettings) -> dict:
    """Per instance: its label, its Counts, and per-speed-bin Counts; plus the scene's false outputs and frames."""
    ims = sorted(gt.T_wo)
    n_inst = max((len(v) for v in gt.T_wo.values()), default=0)
    seqs: list[list[int | None]] = [[] for _ in range(n_inst)]
    bins: list[list[tuple[int, int]]] = [[] for _ in range(n_inst)]
    close: list[list[bool]] = [[] for _ in range(n_inst)]
    labels = [0] * n_inst
    false = 0
    for k, im in enumerate(ims):
        poses, objs, vis = gt.T_wo[im], gt.obj_id[im], gt.visib[im]
        prev = gt.T_wo.get(ims[k - 1]) if k else None
        matched: dict[int, Output] = {}
        outs = outputs.get(im, [])
        pairs = sorted((float(np.linalg.norm(o.T_wo[:3, 3] - poses[g][:3, 3])), oi, g)
                       for oi, o in enumerate(outs) for g in range(len(poses)) if objs[g] == o.obj_id)
        used_o: set[int] = set()
        for d, oi, g in pairs:  # nearest first, one-to-one
            if d >= s.max_t or oi in used_o or g in matched:
                continue
            matched[g] = outs[oi]
            used_o.add(oi)
        false += len(outs) - len(used_o)
        for g in range(len(poses)):
            labels[g] = objs[g]
            if vis[g] < s.visib_min:
                continue
            o = matched.get(g)
            seqs[g].append(None if o is None else o.track_id)
            if prev is not None and g < len(prev):
                v = float(np.linalg.norm(poses[g][:3, 3] - prev[g][:3, 3])) * s.fps
                w = math.radians(_rotation_deg(prev[g][:3, :3], poses[g][:3, :3])) * s.fps
            else:
                v = w = 0.0
            bins[g].append((_speed_bin(v, LINEAR_BINS), _speed_bin(w, ANGULAR_BINS)))
            close[g].append(o is not None and float(np.linalg.norm(o.T_wo[:3, 3] - poses[g][:3, 3])) < s.close_t
                            and _rotation_deg(o.T_wo[:3, :3], poses[g][:3, :3]) < s.close_deg)
    inst = []
    for g in range(n_inst):
        total = Counts(instances=1)
        per_bin: dict[str, Counts] = {}
        for j, ev in enumerate(frame_events(seqs[g])):
            ev.close = int(close[g][j])
            total.add(ev)
            for kind, b in (("linear", bins[g][j][0]), ("angular", bins[g][j][1])):
                per_bin.setdefault(f"{kind}:{b}", Counts()).add(ev)
        inst.append({"obj_id": labels[g], "counts": total, "bins": per_bin})
    return {"instances": inst, "false": false, "frames": len(ims)}


def stability_report(dataset: Path, outputs: dict[int, dict[int, list[Output]]], scene_ids: Sequence[int],
                     settings: StabilitySettings = StabilitySettings()) -> dict:
    """Per object (obj_id), pooled, and per speed bin: Counts and their rates (see the module docstring)."""
    layout = DatasetLayout(Path(dataset))
    per_obj: dict[int, Counts] = {}
    pooled, per_bin = Counts(), {}
    false = frames = 0
    for sid in scene_ids:
        res = scene_stability(read_scene(layout, sid), outputs.get(sid, {}), settings)
        false += res["false"]
        frames += res["frames"]
        for i in res["instances"]:
            per_obj.setdefault(i["obj_id"], Counts()).add(i["counts"])
            pooled.add(i["counts"])
            for b, c in i["bins"].items():
                per_bin.setdefault(b, Counts()).add(c)

    def row(c: Counts) -> dict:
        return {**asdict(c), **c.rates()}

    return {"settings": asdict(settings), "scenes": list(scene_ids), "frames": frames,
            "false_per_100": 100.0 * false / max(frames, 1), "pooled": row(pooled),
            "objects": {str(o): row(c) for o, c in sorted(per_obj.items())},
            "speed_bins": {b: row(c) for b, c in sorted(per_bin.items())}}


def bin_label(key: str) -> str:
    kind, b = key.split(":")
    edges = LINEAR_BINS if kind == "linear" else ANGULAR_BINS
    lo, hi = edges[int(b)], edges[int(b) + 1]
    unit = "m/s" if kind == "linear" else "rad/s"
    return f"{kind} {lo:g}-{hi:g} {unit}" if math.isfinite(hi) else f"{kind} >= {lo:g} {unit}"


def markdown(reports: dict[str, dict], per_object: bool = True) -> str:
    """Tables: pooled per run, per object (covered / re-onsets / id changes), per speed bin."""
    lines = ["| run | covered | re-onsets /100 fr | id changes /100 fr | false /100 fr | close |",
             "|---|---|---|---|---|---|"]
    for name, r in reports.items():
        p = r["pooled"]
        lines.append(f"| {name} | {p['covered']:.3f} | {p['reonsets_per_100']:.2f} | {p['id_changes_per_100']:.2f} "
                     f"| {r['false_per_100']:.1f} | {p['close']:.3f} |")
    if per_object:
        names = list(reports)
        lines += ["", "Per object (covered / re-onsets per 100 frames / id changes per 100 frames):", "",
                  "| obj_id | frames | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
        objs = sorted({int(o) for r in reports.values() for o in r["objects"]})
        for o in objs:
            cells = []
            for n in names:
                c = reports[n]["objects"].get(str(o))
                cells.append("-" if c is None else
                             f"{c['covered']:.2f} / {c['reonsets_per_100']:.1f} / {c['id_changes_per_100']:.1f}")
            frames = next(r["objects"][str(o)]["frames"] for r in reports.values() if str(o) in r["objects"])
            lines.append(f"| {o} | {frames} | " + " | ".join(cells) + " |")
    names = list(reports)
    lines += ["", "Per ground-truth speed (covered / re-onsets per 100 frames / id changes per 100 frames / close):",
              "", "| speed | frames | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    keys = sorted({b for r in reports.values() for b in r["speed_bins"]},
                  key=lambda k: (k.split(":")[0] != "linear", int(k.split(":")[1])))
    for b in keys:
        cells = []
        for n in names:
            c = reports[n]["speed_bins"].get(b)
            cells.append("-" if c is None else f"{c['covered']:.2f} / {c['reonsets_per_100']:.1f} / "
                         f"{c['id_changes_per_100']:.1f} / {c['close']:.2f}")
        frames = next(r["speed_bins"][b]["frames"] for r in reports.values() if b in r["speed_bins"])
        lines.append(f"| {bin_label(b)} | {frames} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _run_name(path: Path, all_paths: Sequence[Path]) -> str:
    """The file's stem, with its folder where another input has the same stem."""
    same = [p for p in all_paths if Path(p).stem == path.stem]
    return f"{path.parent.name}/{path.stem}" if len(same) > 1 else path.stem


def main(argv: list[str] | None = None) -> int:
    from posecore.cli import run_command

    ap = argparse.ArgumentParser(prog="python -m research.stability", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--tracks", type=Path, nargs="*", default=[],
                    help="tracker runs: the HDF5 next to `tracker run`'s CSV (or the CSV: its .h5 is read)")
    ap.add_argument("--estimates", type=Path, nargs="*", default=[],
                    help="per-frame estimates (BOP results CSV): every row is an output, no track ids")
    ap.add_argument("--scenes", type=int, nargs="+", required=True)
    ap.add_argument("--max-t", type=float, default=StabilitySettings.max_t)
    ap.add_argument("--visib-min", type=float, default=StabilitySettings.visib_min)
    ap.add_argument("--no-objects", action="store_true", help="leave the per-object table out")
    ap.add_argument("--out", type=Path, default=None, help="JSON with every count")

    def run() -> int:
        args = ap.parse_args(argv)
        if not args.tracks and not args.estimates:
            raise UserError("give --tracks RUN.h5 and/or --estimates CSV")
        layout = DatasetLayout(args.dataset)
        settings = StabilitySettings(visib_min=args.visib_min, max_t=args.max_t)
        reports = {}
        for p in args.estimates:
            if not p.is_file():
                raise UserError(f"--estimates {p}: file is missing")
            outputs = read_csv_outputs(p, layout, args.scenes)
            reports[_run_name(p, args.estimates)] = stability_report(args.dataset, outputs, args.scenes, settings)
        for p in args.tracks:
            h5 = p.with_suffix(".h5")
            if not h5.is_file():
                raise UserError(f"--tracks {p}: {h5} is missing (tracker run writes it next to its CSV)")
            outputs = read_track_outputs(h5, args.scenes)
            reports[_run_name(h5, args.tracks)] = stability_report(args.dataset, outputs, args.scenes, settings)
        if args.out:
            args.out.write_text(json.dumps(reports, indent=1))
        print(markdown(reports, per_object=not args.no_objects))
        return 0

    return run_command("research.stability", run, False)


if __name__ == "__main__":
    sys.exit(main())
