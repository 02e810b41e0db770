"""``python -m research.real_streams DIR --out OUT``: the authors' real CosyPose streams as a BOP results CSV and
its sidecar, so that the project's tools (``synth wrong-report``, ``tracker run``) read them as they read the
simulator's output.

A stream folder (``robotic_experiment/ros_cosy_tracking/data`` of the authors' repository, and its ``dynamic/``)
holds ``frames_prediction.p`` (per frame, per HOPE object name, a list of 4x4 ``T_co`` in metres),
``frames_px_counts.p`` (the same shape, the visible pixel count of each estimate) and ``scene_camera.json``
(BOP, keys 1..N, ``cam_R_w2c`` / ``cam_t_w2c`` in mm). Written: scene 0, ``im_id`` = the camera key of the frame,
``obj_id`` = the HOPE name's position in alphabetical order (BOP's HOPE ids), score 1 (the stream has none),
frame time ``(im_id - first) / fps``; the sidecar has each row's pixel count and each frame's camera pose.
The pickles are the authors' own files: load only streams you trust (``pickle`` runs code).
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
from pathlib import Path

import numpy as np

from posebop.formats.sidecar import Sidecar, SidecarFrames, sidecar_path, write_sidecar
from posebop.layout import DEFAULT_FPS
from posebop.results import Estimate, write_results
from posecore.cli import ArgumentParser, add_common_options, check_output_path, run_cli
from posecore.errors import UserError
from tracker.measurements import Frame
from tracker.types import Detection

HOPE_NAMES = ("AlphabetSoup", "BBQSauce", "Butter", "Cherries", "ChocolatePudding", "Cookies", "Corn", "CreamCheese",
              "GranolaBars", "GreenBeans", "Ketchup", "MacaroniAndCheese", "Mayo", "Milk", "Mushrooms", "Mustard",
              "OrangeJuice", "Parmesan", "Peaches", "PeasAndCarrots", "Pineapple", "Popcorn", "Raisins",
              "SaladDressing", "Spaghetti", "TomatoSauce", "Tuna", "Yogurt")
_IDS = {name.lower(): k + 1 for k, name in enumerate(HOPE_NAMES)}


def _load_pickle(path: Path):
    if not path.is_file():
        raise UserError(f"{path}: missing (a stream folder holds frames_prediction.p, frames_px_counts.p and "
                        "scene_camera.json)")
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad input file
        raise UserError(f"{path}: not a readable pickle ({type(exc).__name__}: {exc})") from None


def _camera_poses(path: Path) -> tuple[list[int], np.ndarray]:
    try:
        data = json.loads(path.read_text())
        keys = sorted(data, key=int)
        T_wc = []
        for k in keys:
            T_cw = np.eye(4)
            T_cw[:3, :3] = np.asarray(data[k]["cam_R_w2c"], float).reshape(3, 3)
            T_cw[:3, 3] = np.asarray(data[k]["cam_t_w2c"], float) / 1000.0
            T_wc.append(np.linalg.inv(T_cw))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UserError(f"{path}: not a BOP scene_camera.json with cam_R_w2c / cam_t_w2c ({exc})") from None
    return [int(k) for k in keys], np.array(T_wc)


def read_stream(stream: Path, fps: float = DEFAULT_FPS) -> list[Frame]:
    """The authors' stream folder ``stream`` as the tracker's frames (scene 0, one per camera key, in order;
    detections per frame in the order of the HOPE names, then the stream's own order)."""
    stream = Path(stream)
    preds = _load_pickle(stream / "frames_prediction.p")
    counts = _load_pickle(stream / "frames_px_counts.p")
    im_ids, T_wc = _camera_poses(stream / "scene_camera.json")
    if not isinstance(preds, list) or not isinstance(counts, list) or not len(preds) == len(counts) == len(im_ids):
        raise UserError(f"{stream}: frames_prediction.p, frames_px_counts.p and scene_camera.json must have one "
                        f"entry per frame ({len(preds)}, {len(counts)}, {len(im_ids)})")
    frames = []
    t0 = im_ids[0]
    for k, (frame, px) in enumerate(zip(preds, counts, strict=True)):
        dets = []
        for name in sorted(frame):
            obj_id = _IDS.get(str(name).lower())
            if obj_id is None:
                raise UserError(f"{stream / 'frames_prediction.p'}: frame {k}: {name!r} is not a HOPE object name")
            poses, pixels = frame[name], px.get(name, [])
            if len(poses) != len(pixels):
                raise UserError(f"{stream}: frame {k}, {name}: {len(poses)} poses but {len(pixels)} pixel counts")
            dets += [Detection(obj_id, np.asarray(T, float), float(n)) for T, n in zip(poses, pixels, strict=True)]
        frames.append(Frame(0, im_ids[k], (im_ids[k] - t0) / fps, T_wc[k], tuple(dets)))
    return frames


def convert_stream(stream: Path, out_csv: Path, fps: float = DEFAULT_FPS) -> int:
    """Write ``out_csv`` (a BOP results CSV named ``{method}_{dataset}-{split}.csv``) and its sidecar from the
    authors' stream folder ``stream``; returns the number of estimates."""
    frames = read_stream(stream, fps)
    estimates = [Estimate(0, fr.im_id, d.obj_id, 1.0, d.T_co, fr.t) for fr in frames for d in fr.detections]
    n_px = [d.n_px for fr in frames for d in fr.detections]
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    write_results(out_csv, estimates)
    write_sidecar(sidecar_path(out_csv), Sidecar(
        n_px=np.asarray(n_px), t=np.array([e.time for e in estimates]), csv=out_csv.name,
        frames={0: SidecarFrames(np.array([fr.im_id for fr in frames], np.int64),
                                 np.array([fr.t for fr in frames]), np.array([fr.T_wc for fr in frames]))}))
    return len(estimates)


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m research.real_streams",
                       description="Convert the authors' real CosyPose stream (frames_prediction.p, "
                                   "frames_px_counts.p, scene_camera.json) into a BOP results CSV + sidecar.")
    p.add_argument("stream", help="stream folder, e.g. .../robotic_experiment/ros_cosy_tracking/data or its dynamic/")
    p.add_argument("--out", required=True, help="output CSV path, named {method}_{dataset}-{split}.csv "
                                               "(e.g. out/cosypose_RealStatic-test.csv)")
    p.add_argument("--fps", type=float, default=DEFAULT_FPS,
                   help=f"frame rate for the frame times (default {DEFAULT_FPS:g})")
    add_common_options(p)
    return p


def _run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    check_output_path(out)
    if out.suffix != ".csv" or "_" not in out.stem:
        raise UserError(f"--out: {out.name!r} must be named {{method}}_{{dataset}}-{{split}}.csv")
    n = convert_stream(Path(args.stream), out, args.fps)
    print(f"{n} estimates -> {out} (+ {sidecar_path(out).name})")
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_cli("real_streams", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
