"""Pictures: estimate contours on the RGB frames (per-frame estimates red, tracker output green), a video per
scene, the paper's figure-1 plot (angular distance of each estimate to a fixed reference over time) and
precision-recall curves. Software rasterisation with OpenCV (no MuJoCo), matplotlib with the Agg backend."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from posebop.geometry import relative_rotation_angle
from posebop.images import read_rgb
from posebop.layout import DatasetLayout
from posebop.models import PlyMesh, model_path, read_ply
from posebop.results import Estimate
from posebop.scene import read_scene_camera, read_scene_gt
from posebop.video import Mp4Writer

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


def draw_contour(rgb: np.ndarray, mask: np.ndarray, color: tuple[int, int, int], thickness: int = 2) -> None:
    """Draw the outline of ``mask`` onto ``rgb`` in place."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(rgb, contours, -1, color, thickness, lineType=cv2.LINE_AA)


def overlay(rgb: np.ndarray, K: np.ndarray, meshes: Mapping[int, PlyMesh],
            layers: Sequence[tuple[Iterable[Estimate], tuple[int, int, int]]], thickness: int = 2) -> np.ndarray:
    """A copy of ``rgb`` with the contours of each layer's estimates in the layer's colour."""
    out = rgb.copy()
    H, W = rgb.shape[:2]
    for estimates, color in layers:
        for e in estimates:
            if e.obj_id in meshes:
                draw_contour(out, silhouette(meshes[e.obj_id], e.T_co, K, W, H), color, thickness)
    return out


def _by_image(estimates: Iterable[Estimate], scene_id: int) -> dict[int, list[Estimate]]:
    out: dict[int, list[Estimate]] = {}
    for e in estimates:
        if e.scene_id == scene_id:
            out.setdefault(e.im_id, []).append(e)
    return out


def write_scene_overlays(dataset: Path, scene_id: int, per_frame: Sequence[Estimate], tracked: Sequence[Estimate],
                         out_dir: Path, split: str = "test", every: int = 1, video: bool = True,
                         fps: float = 30.0, legend: bool = True,
                         progress: Callable[[int, int], None] | None = None) -> list[Path]:
    """Overlay PNGs of one scene (every ``every``-th frame) and an H.264 MP4 of all overlaid frames (written
    atomically: no partial video after an error); ``progress(frames done, frames)`` after each frame."""
    layout = DatasetLayout(Path(dataset), split)
    cams = read_scene_camera(layout.scene_file(scene_id, "scene_camera.json"))
    ids = {e.obj_id for e in (*per_frame, *tracked)}
    meshes = {i: read_ply(model_path(layout.models_dir, i)) for i in ids if model_path(layout.models_dir, i).is_file()}
    pf, tr = _by_image(per_frame, scene_id), _by_image(tracked, scene_id)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    writer = Mp4Writer(out_dir / f"{scene_id:06d}.mp4", fps) if video else None
    try:
        for n, im_id in enumerate(sorted(cams)):
            img = overlay(read_rgb(layout.rgb(scene_id, im_id)), cams[im_id].K, meshes,
                          [(pf.get(im_id, []), RED), (tr.get(im_id, []), GREEN)])
            if legend:
                cv2.putText(img, "per-frame", (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, RED, 1, cv2.LINE_AA)
                cv2.putText(img, "tracker", (8, 36), cv2.FONT_HERSHEY_SIMPLEX, 0.5, GREEN, 1, cv2.LINE_AA)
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
                 fps: float = 30.0, split: str = "test", gate_m: float = 0.1) -> AngleSeries:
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
    ax.set_title(title)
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
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)
