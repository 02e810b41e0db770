"""Pictures: estimate contours on the RGB frames (per-frame estimates red, tracker output green), a video per
scene, the paper's figure-1 plot (angular distance of each estimate to a fixed reference over time) and
precision-recall curves. Software rasterisation with OpenCV (no MuJoCo), matplotlib with the Agg backend."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from posebop.images import read_rgb
from posebop.layout import DEFAULT_FPS, DatasetLayout
from posebop.models import PlyMesh, model_path, read_ply
from posebop.results import Estimate
from posebop.scene import read_scene_camera, read_scene_gt
from posecore.geometry import relative_rotation_angle
from posecore.lazy import lazy_module
from poseview.video import Mp4Writer

cv2 = lazy_module("cv2")  # imported on first use (its import sets LD_LIBRARY_PATH)

RED = (230, 40, 40)
GREEN = (40, 220, 60)


def silhouette(mesh: PlyMesh, T_co: np.ndarray, K: np.ndarray, width: int, height: int) -> np.ndarray:
    """Boolean mask of a model at pose ``T_co`` (m): its projected triangles filled (faces with a vertex behind
    the camera plane are skipped)."""
    v = mesh.vertices @ T_co[:3, :3].T + T_co[:3, 3]
    mask = np.zeros((height, width), np.uint8)
    z = v[:, 2]
    tri = mesh.faces[np.all(z[mesh.faces] > 1e-3, axis=1)]
    if len(tri) == 0:
        return mask.astype(bool)
    uv = np.stack([K[0, 0] * v[:, 0] / z + K[0, 2], K[1, 1] * v[:, 1] / z + K[1, 2]], axis=1)
    limit = 4 * max(width, height)
    uv = np.clip(uv, -limit, limit)
    pts = np.round(uv[tri] * 16).astype(np.int32)  # 4 bits of sub-pixel precision
    cv2.fillPoly(mask, list(pts), 1, lineType=cv2.LINE_8, shift=4)
    return mask.astype(bool)


def draw_contour(rgb: np.ndarray, mask: np.ndarray, color: tuple[int, int, int], thickness: int = 2,
                 dashed: bool = False) -> None:
    """Draw the outline of ``mask`` onto ``rgb`` in place (``dashed``: 6 px drawn, 5 px left out)."""
    mode = cv2.CHAIN_APPROX_NONE if dashed else cv2.CHAIN_APPROX_SIMPLE
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, mode)
    if not dashed:
        cv2.drawContours(rgb, contours, -1, color, thickness, lineType=cv2.LINE_AA)
        return
    for c in contours:
        pts = c.reshape(-1, 2)
        for k in range(0, len(pts), 11):
            seg = pts[k:k + 7]
            if len(seg) > 1:
                cv2.polylines(rgb, [seg.reshape(-1, 1, 2)], False, color, thickness, lineType=cv2.LINE_AA)


TEXT_BG = (20, 20, 20)
INVALID = (170, 170, 170)  # a track the tracker holds but does not output at that frame


def font_scale(width: int) -> float:
    """Text size for an image ``width`` pixels wide (0.4 at 640 px, readable from 160 px to 4K)."""
    return float(np.clip(width / 1600.0, 0.3, 1.2))


def _overlaps(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def draw_label(rgb: np.ndarray, text: str, x: int, y: int, color: tuple[int, int, int], scale: float,
               taken: list[tuple[int, int, int, int]] | None = None) -> tuple[int, int, int, int]:
    """``text`` in ``color`` on a dark box whose lower-left corner is near (x, y), kept inside the image and, when
    ``taken`` lists the boxes drawn before, moved up (then down) off them; the box ``(x0, y0, x1, y1)`` drawn
    (appended to ``taken``)."""
    H, W = rgb.shape[:2]
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    pad = 2
    h = th + base + 2 * pad
    x0 = int(np.clip(x, 0, max(W - tw - 2 * pad, 0)))
    y1 = int(np.clip(y, h, H))
    if taken:
        for step in [-k for k in range(1, 7)] + list(range(1, 7)) + [0]:
            cand = (x0, y1 - h, x0 + tw + 2 * pad, y1)
            if not any(_overlaps(cand, t) for t in taken):
                break
            y1 = int(np.clip(y + step * (h + 1), h, H))
    y0 = y1 - h
    if taken is not None:
        taken.append((x0, y0, x0 + tw + 2 * pad, y1))
    cv2.rectangle(rgb, (x0, y0), (x0 + tw + 2 * pad, y1), TEXT_BG, thickness=-1)
    cv2.putText(rgb, text, (x0 + pad, y1 - base - pad), cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)
    return x0, y0, x0 + tw + 2 * pad, y1


def object_name(obj_id: int) -> str:
    """The HOPE object's name of a BOP id (``GranolaBars``), else ``obj 9``: a label, never a key."""
    try:
        from poserender.catalog import by_id

        return by_id(int(obj_id)).name
    except (ImportError, KeyError, ValueError, IndexError):
        return f"obj {obj_id}"


@dataclass(frozen=True)
class Outline:
    """One outline to draw: a model at ``T_co`` (m) in ``color``, labelled ``label``; ``dashed``: no GT object of
    its label is there (a false detection or track)."""

    obj_id: int
    T_co: np.ndarray
    color: tuple[int, int, int]
    label: str
    dashed: bool = False
    thickness: int = 2


def overlay(rgb: np.ndarray, K: np.ndarray, meshes: Mapping[int, PlyMesh],
            layers: Sequence[tuple[Iterable[Estimate], tuple[int, int, int]]], thickness: int = 2) -> np.ndarray:
    """A copy of ``rgb`` with the contours of each layer's estimates in the layer's colour (no labels)."""
    return draw_outlines(rgb, K, meshes, [Outline(e.obj_id, e.T_co, color, "", thickness=thickness)
                                          for estimates, color in layers for e in estimates])


def draw_outlines(rgb: np.ndarray, K: np.ndarray, meshes: Mapping[int, PlyMesh], outlines: Sequence[Outline],
                  reserved: Sequence[tuple[int, int, int, int]] = ()) -> np.ndarray:
    """A copy of ``rgb`` with every outline drawn, then every label above its outline's top-left corner (labels
    last, so that no outline crosses a label), off each other and off the ``reserved`` boxes (the legend)."""
    out = rgb.copy()
    H, W = rgb.shape[:2]
    scale = font_scale(W)
    labels = []
    for o in outlines:
        if o.obj_id not in meshes:
            continue
        sil = silhouette(meshes[o.obj_id], o.T_co, K, W, H)
        if not sil.any():
            continue
        draw_contour(out, sil, o.color, o.thickness, dashed=o.dashed)
        if o.label:
            ys, xs = np.nonzero(sil)
            labels.append((o, int(xs.min()), int(ys.min()) - 2))
    taken = list(reserved)
    for o, x, y in labels:
        draw_label(out, o.label, x, y, o.color, scale, taken)
    return out


def _by_image(estimates: Iterable[Estimate], scene_id: int) -> dict[int, list[Estimate]]:
    out: dict[int, list[Estimate]] = {}
    for e in estimates:
        if e.scene_id == scene_id:
            out.setdefault(e.im_id, []).append(e)
    return out


# an outline is of a GT object when a GT instance of its label lies within this share of the object's diameter
MATCH_GATE = 0.25


def _matched(obj_id: int, T_co: np.ndarray, gts: Sequence, diameters: Mapping[int, float]) -> bool:
    gate = MATCH_GATE * diameters.get(obj_id, 0.1)
    return any(g.obj_id == obj_id and np.linalg.norm(g.T_co[:3, 3] - T_co[:3, 3]) < gate for g in gts)


def _track_outlines(h5: Path, scene_id: int) -> dict[int, list[tuple[int, int, np.ndarray, float, bool]]]:
    """im_id -> [(track id, obj id, T_co, score, output)] from a tracker's HDF5 (T_co through the camera pose the
    tracker used at that image)."""
    from posebop.formats.tracks import read_tracks
    from posecore.geometry import invert

    tracks = read_tracks(h5)
    if scene_id not in tracks.scenes:
        return {}
    scene = tracks.scenes[scene_id]
    T_cw = {int(i): invert(T) for i, T in zip(scene.camera_im_id, scene.camera_T_wc, strict=True)}
    out: dict[int, list] = {}
    for tid, rec in scene.tracks.items():
        for k, im_id in enumerate(rec.im_id):
            im = int(im_id)
            if im in T_cw:
                out.setdefault(im, []).append((tid, rec.obj_id, T_cw[im] @ rec.T_wo[k], float(rec.score[k]),
                                               bool(rec.valid[k])))
    return out


def frame_outlines(per_frame: Sequence[Estimate], tracked: Sequence[Estimate], states: Sequence[tuple] | None,
                   gts: Sequence, diameters: Mapping[int, float]) -> list[Outline]:
    """What one frame shows: per-frame estimates (red, ``name score``), the tracker's output (green; with its
    HDF5 states ``T<id> name score``, and the tracks it holds without outputting them grey ``not output``);
    dashed where no GT object of that label is near (the ``no GT`` suffix)."""
    def item(obj_id, T_co, color, text, thickness=2):
        ok = _matched(obj_id, T_co, gts, diameters)
        return Outline(obj_id, T_co, color, text + ("" if ok else " no GT"), dashed=not ok, thickness=thickness)

    out = [item(e.obj_id, e.T_co, RED, f"{object_name(e.obj_id)} {e.score:.2f}", 1) for e in per_frame]
    if states is None:
        out += [item(e.obj_id, e.T_co, GREEN, f"{object_name(e.obj_id)} {e.score:.2f}") for e in tracked]
    else:
        for tid, obj_id, T_co, score, output in states:
            name = f"T{tid} {object_name(obj_id)}"
            out.append(item(obj_id, T_co, GREEN, f"{name} {score:.2f}") if output
                       else item(obj_id, T_co, INVALID, f"{name} not output", 1))
    return out


def draw_stamp(rgb: np.ndarray, text: str) -> None:
    """The frame stamp (scene, frame, time) at the bottom-left corner, in place."""
    draw_label(rgb, text, 0, rgb.shape[0], (255, 255, 255), font_scale(rgb.shape[1]))


def draw_legend(rgb: np.ndarray, with_states: bool) -> list[tuple[int, int, int, int]]:
    """The legend at the top-left corner, in place; its boxes."""
    scale = font_scale(rgb.shape[1])
    entries = [("per-frame", RED), ("tracker", GREEN)] + ([("not output", INVALID)] if with_states else []) + \
        [("dashed: no GT object", (255, 255, 255))]
    y, boxes = 0, []
    for text, color in entries:
        (_, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        boxes.append(draw_label(rgb, text, 0, y + th + base + 4, color, scale))
        y = boxes[-1][3] + 1
    return boxes


def write_scene_overlays(dataset: Path, scene_id: int, per_frame: Sequence[Estimate], tracked: Sequence[Estimate],
                         out_dir: Path, split: str = "test", every: int = 1, video: bool = True,
                         fps: float = DEFAULT_FPS, legend: bool = True, h5: Path | None = None,
                         progress: Callable[[int, int], None] | None = None) -> list[Path]:
    """Overlay PNGs of one scene (every ``every``-th frame) and an H.264 MP4 of all overlaid frames (written
    atomically: no partial video after an error); ``progress(frames done, frames)`` after each frame. Each outline
    is labelled (:func:`frame_outlines`; with the tracker's HDF5 ``h5``, track ids and the tracks not output),
    each frame stamped with its scene, image id and time (scene_extra.h5's timestamps, else im_id / fps)."""
    from posebop.models import read_models_info

    layout = DatasetLayout(Path(dataset), split)
    cams = read_scene_camera(layout.scene_file(scene_id, "scene_camera.json"))
    gt_path = layout.scene_file(scene_id, "scene_gt.json")
    gt = read_scene_gt(gt_path) if gt_path.is_file() else {}
    infos = read_models_info(layout.models_dir / "models_info.json")
    diameters = {i: info.diameter for i, info in infos.items()}  # m
    states = _track_outlines(Path(h5), scene_id) if h5 is not None else None
    ids = {e.obj_id for e in (*per_frame, *tracked)} | {s[1] for ss in (states or {}).values() for s in ss}
    meshes = {i: read_ply(model_path(layout.models_dir, i)) for i in ids if model_path(layout.models_dir, i).is_file()}
    times = {i: i / fps for i in cams}
    if layout.scene_h5(scene_id).is_file():
        from posebop.formats.scene_extra import read_scene_extra

        extra = read_scene_extra(layout.scene_h5(scene_id))
        times = {i: float(extra.timestamps[i]) if i < extra.frames else i / fps for i in cams}
    pf, tr = _by_image(per_frame, scene_id), _by_image(tracked, scene_id)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    writer = Mp4Writer(out_dir / f"{scene_id:06d}.mp4", fps) if video else None
    last = max(cams) if cams else 0
    try:
        for n, im_id in enumerate(sorted(cams)):
            outlines = frame_outlines(pf.get(im_id, []), tr.get(im_id, []),
                                      None if states is None else states.get(im_id, []), gt.get(im_id, []),
                                      diameters)
            rgb = read_rgb(layout.rgb(scene_id, im_id))
            reserved = draw_legend(np.zeros_like(rgb), states is not None) if legend else []
            img = draw_outlines(rgb, cams[im_id].K, meshes, outlines, reserved)
            if legend:
                draw_legend(img, states is not None)
            draw_stamp(img, f"scene {scene_id}  frame {im_id}/{last}  t {times[im_id]:.2f} s")
            if n % every == 0:
                path = out_dir / f"{scene_id:06d}_{im_id:06d}.png"
                cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
                written.append(path)
            if writer is not None:
                writer.write(img)
            if progress is not None:
                progress(n + 1, len(cams))
        if writer is not None and writer.frames:
            written.append(writer.close())
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    return written


@dataclass(frozen=True)
class AngleSeries:
    """Angular distance (deg) of estimates of one GT instance to a fixed reference orientation, over time."""

    label: str
    t: np.ndarray
    angle_deg: np.ndarray


def angle_series(dataset: Path, scene_id: int, gt_id: int, estimates: Sequence[Estimate], label: str,
                 fps: float = DEFAULT_FPS, split: str = "test", gate_m: float = 0.1) -> AngleSeries:
    """The paper's figure 1: for GT instance ``gt_id``, the world-frame rotation of each estimate of its label
    within ``gate_m`` of it, compared with the instance's world rotation in the first frame."""
    layout = DatasetLayout(Path(dataset), split)
    gt = read_scene_gt(layout.scene_file(scene_id, "scene_gt.json"))
    cams = read_scene_camera(layout.scene_file(scene_id, "scene_camera.json"))
    first = min(gt)
    obj_id = gt[first][gt_id].obj_id
    T_wc0 = np.linalg.inv(cams[first].T_cw) if cams[first].T_cw is not None else np.eye(4)
    R_ref = (T_wc0 @ gt[first][gt_id].T_co)[:3, :3]
    ts, angles = [], []
    for e in estimates:
        if e.scene_id != scene_id or e.obj_id != obj_id or e.im_id not in gt:
            continue
        g = gt[e.im_id][gt_id]
        if np.linalg.norm(e.T_co[:3, 3] - g.T_co[:3, 3]) > gate_m:
            continue
        cam = cams[e.im_id]
        T_wc = np.linalg.inv(cam.T_cw) if cam.T_cw is not None else np.eye(4)
        ts.append(e.im_id / fps)
        angles.append(math.degrees(relative_rotation_angle(R_ref, (T_wc @ e.T_co)[:3, :3])))
    order = np.argsort(ts)
    return AngleSeries(label, np.asarray(ts)[order], np.asarray(angles)[order])


def plot_angle_series(series: Sequence[AngleSeries], out: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=120)
    styles = [dict(color="tab:red", marker=".", linestyle="none", markersize=4),
              dict(color="tab:green", linewidth=1.8)]
    for s, style in zip(series, styles * len(series), strict=False):
        ax.plot(s.t, s.angle_deg, label=s.label, **style)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("angle to reference [deg]")
    ax.set_title(textwrap.fill(title, 80), fontsize=10)  # wrapped: a title wider than the figure is cut off
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)


def plot_pr_curves(curves: Mapping[str, tuple[Sequence[float], Sequence[float]]], out: Path,
                   points: Mapping[str, tuple[float, float]] | None = None, title: str = "") -> Path:
    """Precision (y) against recall (x), one line per curve; ``points`` are single operating points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4), dpi=120)
    for name, (recall, precision) in curves.items():
        ax.plot(recall, precision, marker=".", label=name)
    for name, (r, p) in (points or {}).items():
        ax.plot([r], [p], marker="*", markersize=12, linestyle="none", label=name)
    ax.set_xlabel("recall (BOP AR)")
    ax.set_ylabel("precision")
    ax.set_title(textwrap.fill(title, 48), fontsize=10)  # wrapped: a title wider than the figure is cut off
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)
