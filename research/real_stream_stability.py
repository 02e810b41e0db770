"""Output stability on the authors' real CosyPose streams (no ground truth): both trackers on the same estimates.

    python -m research.real_stream_stability --authors-src DIR [--streams DIR] [--out results/real_streams.md]

``--streams`` is the authors' ``robotic_experiment/ros_cosy_tracking/data`` (the static stream; its ``dynamic/``
the dynamic one; default: under ``--authors-src``). Our tracker runs with the shipped presets of the stream's
motion (static: constant pose, dynamic: constant velocity), the authors' tracker (``research.authors_tracker``)
with their parameter set and their two published output points for the same motion. Both see the same
estimates, pixel counts, times and camera poses (``research.real_streams``); our same-label suppression takes
its radii from the bundled HOPE stand-ins (the real models are not in the streams).

What is counted, per label, on the *valid* outputs only (world poses through the stream's camera poses):

- **Instances.** The static stream holds still objects, two of them of one label (Corn 0.33 m apart, Peaches
  0.15 m apart): each label's instances are the clusters of its per-frame estimates (densest first, 50 mm,
  seen in >= 10 % of the frames; ``synth wrong-report``'s rule) and a valid output belongs to the nearest
  instance within ``MATCH_M``; one farther from all is a *stray* output. The dynamic stream's objects move and
  it shows one instance per label (its several estimates of one label in one frame lie within 4 cm): every
  valid output of a label belongs to that label's one instance.
- **The followed output.** Where an instance has several valid outputs in one frame (a *duplicate frame*), the
  one followed is the output of the track followed at the instance's previous covered frame if it is among
  them, else the one nearest to that frame's followed output, else the first in the tracker's order.
- **covered**: frames with a followed output; **id changes**: covered frames whose followed track differs from
  the one at the instance's previous covered frame (across gaps too); **of them jumps**: id changes whose new
  output lies more than 0.10 m or 10 deg (the authors' association gate) from the old track's last followed
  output, i.e. the new track holds another pose hypothesis (a rotation flip, a gross error); **flicker**: on
  -> off transitions (covered at frame k-1, not at k); **duplicate frames**: as above; **stray**: as above
  (static only).
- **Jitter** (static): over consecutive frames whose followed output comes from the same track, the change of
  its world translation (mm) and rotation (deg); the table gives the median and the RMS over all such pairs of
  all instances of the stream.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from posecore.cli import ArgumentParser, add_common_options, run_cli
from posecore.errors import UserError
from posecore.geometry import relative_rotation_angle
from research.real_streams import HOPE_NAMES, read_stream
from tracker.measurements import Frame

MATCH_M = 0.05  # m: a static stream's valid output farther than this from every instance of its label is stray
MIN_SUPPORT = 0.1  # fraction of the frames a static instance's cluster must be seen in
JUMP_M, JUMP_DEG = 0.10, 10.0  # an id change across more than this is a new pose hypothesis (the authors' gate)
STREAMS = {  # name -> (folder under the authors' data folder, motion, instances)
    "static": ("", "const-pose", "still"),
    "dynamic": ("dynamic", "const-velocity", "one-per-label"),
}
OUR_PRESETS = {"const-pose": ("const-pose-precision", "const-pose-recall"),
               "const-velocity": ("const-velocity-precision", "const-velocity-recall")}


@dataclass
class Output:
    """One valid output in one frame: label, world pose (4x4, m), the id of the track it comes from."""

    obj_id: int
    T_wo: np.ndarray
    track_id: int


Outputs = dict[int, list[Output]]  # im_id -> the frame's valid outputs, in the tracker's order


# ------------------------------------------------------------------------------------------ the counts
@dataclass
class InstanceCounts:
    """Stability counts of one instance (or a sum of them: every field adds)."""

    frames: int = 0  # frames of the stream
    covered: int = 0
    id_changes: int = 0
    id_jumps: int = 0  # id changes whose new output is > JUMP_M or > JUMP_DEG from the last one of the old track
    flicker: int = 0  # on -> off transitions
    duplicate_frames: int = 0
    jitter_mm: list[float] = field(default_factory=list)  # per same-track consecutive pair
    jitter_deg: list[float] = field(default_factory=list)

    def add(self, other: InstanceCounts) -> None:
        for k, v in vars(other).items():
            setattr(self, k, getattr(self, k) + v)


def follow(per_frame: Sequence[Sequence[Output]]) -> tuple[list[Output | None], int]:
    """The followed output of one instance in each frame (None: no valid output) from the frame's valid outputs
    of that instance, and the number of duplicate frames (see the module docstring for the rule)."""
    followed: list[Output | None] = []
    last: Output | None = None
    duplicates = 0
    for outs in per_frame:
        if not outs:
            followed.append(None)
            continue
        duplicates += len(outs) > 1
        pick = outs[0]
        if last is not None and len(outs) > 1:
            same = [o for o in outs if o.track_id == last.track_id]
            pick = same[0] if same else min(outs, key=lambda o: float(np.linalg.norm(o.T_wo[:3, 3] - last.T_wo[:3, 3])))
        followed.append(pick)
        last = pick
    return followed, duplicates


def instance_counts(per_frame: Sequence[Sequence[Output]]) -> InstanceCounts:
    """Counts of one instance over the stream's frames, from each frame's valid outputs of it."""
    followed, dup = follow(per_frame)
    c = InstanceCounts(frames=len(per_frame), duplicate_frames=dup)
    last: Output | None = None
    prev: Output | None = None  # the previous frame's followed output (None: off)
    for o in followed:
        if o is None:
            c.flicker += prev is not None
        else:
            c.covered += 1
            if last is not None and o.track_id != last.track_id:
                c.id_changes += 1
                c.id_jumps += (float(np.linalg.norm(o.T_wo[:3, 3] - last.T_wo[:3, 3])) > JUMP_M
                               or math.degrees(relative_rotation_angle(last.T_wo[:3, :3], o.T_wo[:3, :3])) > JUMP_DEG)
            if prev is not None and prev.track_id == o.track_id:
                c.jitter_mm.append(1000.0 * float(np.linalg.norm(o.T_wo[:3, 3] - prev.T_wo[:3, 3])))
                c.jitter_deg.append(math.degrees(relative_rotation_angle(prev.T_wo[:3, :3], o.T_wo[:3, :3])))
            last = o
        prev = o
    return c


def still_instances(frames: Sequence[Frame]) -> dict[int, list[np.ndarray]]:
    """obj_id -> world positions (m) of its still instances: ``synth wrong-report``'s clusters of its per-frame
    estimates (:func:`synth.api.instance_clusters`), each at its members' median."""
    from synth.api import instance_clusters

    pos: dict[int, list[np.ndarray]] = {}
    ims: dict[int, list[int]] = {}
    for fr in frames:
        for d in fr.detections:
            pos.setdefault(d.obj_id, []).append((fr.T_wc @ d.T_co)[:3, 3])
            ims.setdefault(d.obj_id, []).append(fr.im_id)
    out: dict[int, list[np.ndarray]] = {}
    for obj, p in pos.items():
        p_arr = np.array(p)
        for members in instance_clusters(p_arr, np.array(ims[obj]), len(frames), MIN_SUPPORT):
            out.setdefault(obj, []).append(np.median(p_arr[members], axis=0))
    return out


def stream_counts(im_ids: Sequence[int], outputs: Outputs,
                  instances: Mapping[int, Sequence[np.ndarray]] | None) -> tuple[dict[int, InstanceCounts], int]:
    """Per label the summed counts of its instances, and the number of stray outputs. ``instances``: obj_id ->
    still instance positions (each valid output goes to the nearest within ``MATCH_M``, else it is stray), or
    None: one instance per label, which takes every valid output of the label."""
    labels = sorted({o.obj_id for outs in outputs.values() for o in outs} | set(instances or ()))
    stray = 0
    per_inst: dict[tuple[int, int], list[list[Output]]] = {}
    for k, im in enumerate(im_ids):
        for o in outputs.get(im, []):
            g = 0
            if instances is not None:
                refs = instances.get(o.obj_id, [])
                d = [float(np.linalg.norm(o.T_wo[:3, 3] - r)) for r in refs]
                if not d or min(d) > MATCH_M:
                    stray += 1
                    continue
                g = int(np.argmin(d))
            per_inst.setdefault((o.obj_id, g), [[] for _ in im_ids])[k].append(o)
    out = {obj: InstanceCounts() for obj in labels}
    for (obj, _), seq in sorted(per_inst.items()):
        out[obj].add(instance_counts(seq))
    for c in out.values():
        c.frames = len(im_ids)
    return out, stray


def summary(per_label: Mapping[int, InstanceCounts], stray: int) -> dict:
    """The stream's totals and jitter statistics (median and RMS over the same-track consecutive pairs)."""
    tot = InstanceCounts()
    for c in per_label.values():
        tot.add(c)
    mm, deg = np.array(tot.jitter_mm), np.array(tot.jitter_deg)

    def stat(x: np.ndarray, f: Callable) -> float | None:
        return float(f(x)) if len(x) else None

    return {"covered": tot.covered, "id_changes": tot.id_changes, "id_jumps": tot.id_jumps, "flicker": tot.flicker,
            "duplicate_frames": tot.duplicate_frames, "stray": stray, "jitter_pairs": len(mm),
            "jitter_mm_median": stat(mm, np.median), "jitter_deg_median": stat(deg, np.median),
            "jitter_mm_rms": stat(mm, lambda x: np.sqrt(np.mean(x ** 2))),
            "jitter_deg_rms": stat(deg, lambda x: np.sqrt(np.mean(x ** 2)))}


# ------------------------------------------------------------------------------------------- the runs
def our_config(preset: str, overrides: Sequence[str] = ()):
    """A shipped preset with ``section.key=value`` overrides over it."""
    from tracker.config import load_config

    return load_config(preset=preset, overrides=list(overrides))


def describe_ours(preset: str, overrides: Sequence[str] = ()) -> str:
    c = our_config(preset, overrides)
    return (f"our tracker, {c.motion.model}, tau_t {c.output.tau_t:.3g} m^3, tau_r {c.output.tau_r:.3g} rad^3, "
            f"gate {c.association.gate_t:g} m / {c.association.gate_r_deg:g} deg, output from measurement "
            f"{max(c.output.min_meas, 1)} on")


def describe_theirs(motion: str, point: str) -> str:
    from research.authors_tracker import AUTHORS_PARAMS, AUTHORS_POINTS

    p = AUTHORS_PARAMS[motion]
    return (f"their {motion} set, their {point}-oriented point: tau_t {p['t_validity_treshold']:.3g}, tau_r "
            f"{AUTHORS_POINTS[motion][point]:.3g}, gate {p['outlier_rejection_treshold_trans']:g} m / "
            f"{math.degrees(p['outlier_rejection_treshold_rot']):g} deg, overlap radius {p['reject_overlaps']:g} m")


def run_ours(frames: Sequence[Frame], preset: str, overrides: Sequence[str] = ()) -> Outputs:
    """Our tracker (a shipped preset with ``section.key=value`` overrides) over the frames: valid outputs."""
    from posebop.models import read_models_info
    from poserender.library import default_models_dir
    from tracker.tracker import Tracker

    cfg = our_config(preset, overrides)
    # the bundled HOPE stand-ins' sizes: the suppression radius per label (the real models are not here)
    tracker = Tracker(cfg, read_models_info(default_models_dir() / "models_info.json"))
    out: Outputs = {}
    for fr in frames:
        tracker.update(fr.t, fr.T_wc, list(fr.detections))
        out[fr.im_id] = [Output(s.obj_id, s.T_wo, s.track_id) for s in tracker.predict(fr.t) if s.valid]
    return out


def run_theirs(frames: Sequence[Frame], authors_src: Path, motion: str) -> dict[str, Outputs]:
    """The authors' tracker with their parameter set for ``motion``: valid outputs at each published point."""
    from research.authors_tracker import (
        AUTHORS_PARAMS,
        AUTHORS_POINTS,
        authors_params,
        authors_valid,
        load_authors,
        run_scene,
    )

    mods = load_authors(authors_src)
    params = authors_params(mods, motion)
    got, _ = run_scene(mods, frames, params)
    T_wc = {fr.im_id: fr.T_wc for fr in frames}
    tau_t = AUTHORS_PARAMS[motion]["t_validity_treshold"]
    res: dict[str, Outputs] = {}
    for point, tau_r in AUTHORS_POINTS[motion].items():
        outs: Outputs = {}
        for (_, im), (T_co, obj, track, pos, vt, vr, det, _, _) in got.items():
            ok = authors_valid(obj, pos, vt, vr, det, tau_t, tau_r, float(params.reject_overlaps))
            outs[im] = [Output(int(obj[i]), T_wc[im] @ T_co[i], int(track[i])) for i in np.nonzero(ok)[0]]
        res[f"authors, {point}"] = outs
    return res


def measure(streams_dir: Path, authors_src: Path | None, overrides: Sequence[str] = (),
            log: Callable[[str], None] = print) -> dict:
    """Every stream x configuration: per-label counts and the stream's summary (a JSON-ready dict)."""
    report: dict = {"streams": {}}
    for name, (sub, motion, kind) in STREAMS.items():
        frames = read_stream(Path(streams_dir) / sub)
        im_ids = [fr.im_id for fr in frames]
        inst = still_instances(frames) if kind == "still" else None
        est = {}
        for fr in frames:
            for d in fr.detections:
                est.setdefault(d.obj_id, set()).add(fr.im_id)
        runs: dict[str, Outputs] = {}
        desc: dict[str, str] = {}
        for preset in OUR_PRESETS[motion]:
            log(f"  {name}: {preset}")
            runs[preset], desc[preset] = run_ours(frames, preset), describe_ours(preset)
            if overrides:
                key = f"{preset} + {', '.join(overrides)}"
                runs[key], desc[key] = run_ours(frames, preset, overrides), describe_ours(preset, overrides)
        if authors_src is not None:
            log(f"  {name}: the authors' tracker ({motion})")
            runs.update(run_theirs(frames, authors_src, motion))
            desc.update({f"authors, {p}": describe_theirs(motion, p) for p in ("precision", "recall")})
        configs = {}
        for cname, outs in runs.items():
            per_label, stray = stream_counts(im_ids, outs, inst)
            configs[cname] = {"description": desc[cname], "summary": summary(per_label, stray),
                              "labels": {str(o): {k: v for k, v in asdict(c).items() if not k.startswith("jitter")}
                                         for o, c in per_label.items()}}
        report["streams"][name] = {
            "frames": len(frames), "motion": motion, "instances": kind,
            "still_instances": {str(o): len(v) for o, v in (inst or {}).items()},
            "estimate_frames": {str(o): len(v) for o, v in sorted(est.items())}, "configs": configs}
    return report


# ------------------------------------------------------------------------------------------- the page
def _name(obj: int) -> str:
    return HOPE_NAMES[obj - 1] if 1 <= obj <= len(HOPE_NAMES) else str(obj)


def _f(x: float | None, nd: int) -> str:
    return "-" if x is None else f"{x:.{nd}f}"


def markdown(report: dict, commands: Sequence[str]) -> str:
    lines = ["# Output stability on the authors' real CosyPose streams", "", "```", *commands, "```", "",
             "What is counted" + (__doc__ or "").split("What is counted", 1)[1].rstrip(), ""]
    for sname, s in report["streams"].items():
        lines += [f"## {sname.capitalize()} stream ({s['frames']} frames, {s['motion']})", "",
                  *[f"- {cname}: {c['description']}" for cname, c in s["configs"].items()], "",
                  "| configuration | id changes (of them jumps) | flicker | covered | duplicate frames | stray | "
                  "jitter median mm / deg | jitter RMS mm / deg |", "|---|---|---|---|---|---|---|---|"]
        for cname, c in s["configs"].items():
            m = c["summary"]
            lines.append(f"| {cname} | {m['id_changes']} ({m['id_jumps']}) | {m['flicker']} | {m['covered']} | "
                         f"{m['duplicate_frames']} | {m['stray'] if s['instances'] == 'still' else '-'} | "
                         f"{_f(m['jitter_mm_median'], 2)} / {_f(m['jitter_deg_median'], 2)} | "
                         f"{_f(m['jitter_mm_rms'], 2)} / {_f(m['jitter_deg_rms'], 2)} |")
        names = list(s["configs"])
        labels = sorted({int(o) for c in s["configs"].values() for o, v in c["labels"].items() if v["covered"]})
        lines += ["", "Per label (id changes / flicker / covered frames; estimates: frames with an estimate of "
                  "the label" + ("; instances: still instances found" if s["instances"] == "still" else "") + "):",
                  "", "| label | estimates | " + ("instances | " if s["instances"] == "still" else "")
                  + " | ".join(names) + " |",
                  "|---|---|" + ("---|" if s["instances"] == "still" else "") + "---|" * len(names)]
        for o in labels:
            cells = []
            for n in names:
                v = s["configs"][n]["labels"].get(str(o))
                cells.append("-" if v is None else f"{v['id_changes']} / {v['flicker']} / {v['covered']}")
            inst = f"{s['still_instances'].get(str(o), 0)} | " if s["instances"] == "still" else ""
            lines.append(f"| {_name(o)} | {s['estimate_frames'].get(str(o), 0)} | {inst}" + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m research.real_stream_stability",
                       description="Valid-output id changes, flicker, coverage and jitter of our tracker and the "
                                   "authors' on their real CosyPose streams.")
    p.add_argument("--authors-src", type=Path,
                   help="a checkout of the authors' code (its sam/ folder); without it only our tracker runs")
    p.add_argument("--streams", type=Path, help="the authors' robotic_experiment/ros_cosy_tracking/data "
                                                "(default: under --authors-src)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="also run each of our presets with this tracker config change (repeatable: all at once)")
    p.add_argument("--out", type=Path, help="Markdown page to write (and its .json beside it)")
    add_common_options(p)
    return p


def _run(args: argparse.Namespace) -> int:
    streams = args.streams
    if streams is None:
        if args.authors_src is None:
            raise UserError("--streams DIR or --authors-src DIR is needed (where the real streams are)")
        streams = Path(args.authors_src) / "robotic_experiment" / "ros_cosy_tracking" / "data"
    rep = measure(streams, args.authors_src, args.overrides)
    cmd = "python -m research.real_stream_stability" + "".join(
        f" --{k} {v}" for k, v in (("authors-src", args.authors_src), ("streams", args.streams)) if v) + "".join(
        f" --set {o}" for o in args.overrides) + (f" --out {args.out}" if args.out else "")
    page = markdown(rep, [cmd])
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(page)
        args.out.with_suffix(".json").write_text(json.dumps(rep, indent=1) + "\n")
    print(page)
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_cli("real_stream_stability", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
