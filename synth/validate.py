"""``synth validate``: checks that a folder is a complete, self-consistent BOP dataset.

Format: every file present and parseable, fields and types right, image sizes and K as in camera.json, one
mask pair and one gt_info record per GT instance. Consistency: ``mask_visib`` inside ``mask``; gt_info pixel
counts equal the masks; model vertices projected with the GT pose land in the mask; visible vertices agree with
the depth image (nothing in front of the observed surface, some vertex on it), which catches a wrong pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from bop.errors import BopFormatError
from bop.images import read_depth, read_mask, read_rgb
from bop.layout import SCENE_FILES, DatasetLayout
from bop.models import model_path, read_models_info, read_ply
from bop.scene import read_camera_json, read_scene_camera, read_scene_gt, read_scene_gt_info, read_targets

# A visible point may lie up to bop_toolkit's visibility delta (15 mm) behind the surface that is seen (e.g. where
# two moving objects interpenetrate), so "some visible point is on the seen surface" is checked with that delta.
DEPTH_TOL = 0.015  # m
MIN_POINTS = 20  # visible surface points needed before the depth checks say anything
MASK_FRACTION_MIN = 0.98


@dataclass
class ValidationReport:
    root: Path
    problems: list[str] = field(default_factory=list)
    scenes: int = 0
    images: int = 0
    instances: int = 0

    @property
    def ok(self) -> bool:
        return not self.problems

    def add(self, msg: str) -> None:
        self.problems.append(msg)

    def __str__(self) -> str:
        head = (f"{self.root}: {self.scenes} scene(s), {self.images} image(s), {self.instances} GT instance(s): "
                + ("OK" if self.ok else f"{len(self.problems)} problem(s)"))
        shown = self.problems[:50]
        more = [f"... and {len(self.problems) - 50} more"] if len(self.problems) > 50 else []
        return "\n".join([head, *("  - " + p for p in shown), *more])


def surface_points(mesh, max_points: int = 4000) -> np.ndarray:
    """Vertices plus 4 points inside every face (centroid and three off-centre barycentric points), so that
    coarse meshes (a cylinder made of long side triangles) still have points all over their surface; thinned
    by a fixed stride to at most ``max_points``."""
    tri = mesh.vertices[mesh.faces]
    bary = np.array([[1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])
    inner = np.einsum("bk,fkd->fbd", bary, tri).reshape(-1, 3)
    pts = np.concatenate([mesh.vertices, inner])
    stride = int(np.ceil(len(pts) / max_points))
    return pts[::stride]


def _neighbourhood(img: np.ndarray, v: np.ndarray, u: np.ndarray, fill) -> np.ndarray:
    """Values of the 3x3 neighbourhood of each pixel (v, u): shape (9, n), ``fill`` outside the image."""
    pad = np.pad(img, 1, constant_values=fill)
    return np.stack([pad[v + 1 + dv, u + 1 + du] for dv in (-1, 0, 1) for du in (-1, 0, 1)])


def _check_instance(report: ValidationReport, where: str, pts: np.ndarray, T_co: np.ndarray, K: np.ndarray,
                    mask: np.ndarray, visib: np.ndarray, near_depth: np.ndarray) -> None:
    """``near_depth``: the depth image with 0 (no surface) replaced by +inf."""
    H, W = mask.shape
    pc = pts @ T_co[:3, :3].T + T_co[:3, 3]
    front = pc[:, 2] > 1e-3
    if not front.any():
        if mask.any():
            report.add(f"{where}: mask is not empty but the object is behind the camera")
        return
    pc = pc[front]
    u = np.round(K[0, 0] * pc[:, 0] / pc[:, 2] + K[0, 2]).astype(int)
    v = np.round(K[1, 1] * pc[:, 1] / pc[:, 2] + K[1, 2]).astype(int)
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    if inside.sum() < 3:
        return
    u, v, z = u[inside], v[inside], pc[inside, 2]
    frac = _neighbourhood(mask, v, u, False).any(axis=0).mean()
    if frac < MASK_FRACTION_MIN:
        report.add(f"{where}: only {frac:.0%} of the projected model surface points fall in the mask (pose and "
                   "mask disagree)")
    core = _neighbourhood(visib, v, u, False).all(axis=0)
    if core.sum() >= 3:
        # nearest surface around each point's pixel (3x3): never behind the point when the pose is right
        d = _neighbourhood(near_depth, v[core], u[core], np.inf).min(axis=0)
        z = z[core]
        ok = np.isfinite(d)
        if ok.sum() >= MIN_POINTS:
            behind = float(np.max(d[ok] - z[ok]))
            closest = float(np.min(np.abs(d[ok] - z[ok])))
            if behind > 0.01 or closest > DEPTH_TOL:
                report.add(f"{where}: depth image and GT pose disagree (a visible surface point lies "
                           f"{1000 * behind:.1f} mm in front of the surface; the closest is {1000 * closest:.1f} "
                           "mm off it)")


def _validate_scene(layout: DatasetLayout, sid: int, cam, infos: dict, verts: dict, geometry: bool,
                    every: int) -> ValidationReport:
    """All checks of one scene, in a report of its own (scenes run in parallel)."""
    report = ValidationReport(layout.root)
    report.scenes += 1
    try:
        for name in SCENE_FILES:
            if not layout.scene_file(sid, name).is_file():
                raise BopFormatError(f"{layout.scene_file(sid, name)}: file is missing")
        gt = read_scene_gt(layout.scene_file(sid, "scene_gt.json"))
        cams = read_scene_camera(layout.scene_file(sid, "scene_camera.json"))
        gti = read_scene_gt_info(layout.scene_file(sid, "scene_gt_info.json"))
    except BopFormatError as exc:
        report.add(str(exc))
        return report
    if set(gt) != set(cams) or set(gt) != set(gti):
        report.add(f"{layout.scene_dir(sid)}: scene_gt, scene_camera and scene_gt_info list different images")
    for n_im, im_id in enumerate(sorted(gt)):
        report.images += 1
        where_im = f"scene {sid} image {im_id}"
        insts = gt[im_id]
        info = gti.get(im_id, [])
        if len(info) != len(insts):
            report.add(f"{where_im}: {len(insts)} GT instances but {len(info)} gt_info records")
            continue
        try:
            rgb = read_rgb(layout.rgb(sid, im_id))
            depth = read_depth(layout.depth(sid, im_id), cams[im_id].depth_scale)
        except BopFormatError as exc:
            report.add(str(exc))
            continue
        if rgb.shape[:2] != (cam.height, cam.width) or depth.shape != (cam.height, cam.width):
            report.add(f"{where_im}: image size differs from camera.json ({cam.width}x{cam.height})")
            continue
        if not np.allclose(cams[im_id].K, cam.K, atol=1e-6):
            report.add(f"{where_im}: cam_K differs from camera.json")
        check_geometry = geometry and n_im % every == 0
        near_depth = np.where(depth > 0, depth, np.inf)
        for gt_id, (inst, inf) in enumerate(zip(insts, info, strict=True)):
            report.instances += 1
            where = f"{where_im} gt {gt_id} (obj {inst.obj_id})"
            if inst.obj_id not in infos:
                report.add(f"{where}: object id not in models_info.json")
            try:
                mask = read_mask(layout.mask(sid, im_id, gt_id))
                visib = read_mask(layout.mask_visib(sid, im_id, gt_id))
            except BopFormatError as exc:
                report.add(str(exc))
                continue
            if mask.shape != depth.shape or visib.shape != depth.shape:
                report.add(f"{where}: mask size differs from the image")
                continue
            if np.any(visib & ~mask):
                report.add(f"{where}: mask_visib has pixels outside mask")
            if int(visib.sum()) != inf.px_count_visib:
                report.add(f"{where}: px_count_visib {inf.px_count_visib} but mask_visib has {visib.sum()}")
            if int(mask.sum()) > inf.px_count_all:
                report.add(f"{where}: px_count_all {inf.px_count_all} is below the in-image mask {mask.sum()}")
            expect = inf.px_count_visib / inf.px_count_all if inf.px_count_all else 0.0
            if abs(inf.visib_fract - expect) > 1e-6:
                report.add(f"{where}: visib_fract {inf.visib_fract} != px_count_visib / px_count_all")
            if check_geometry and inst.obj_id in verts:
                _check_instance(report, where, verts[inst.obj_id], inst.T_co, cam.K, mask, visib, near_depth)
    return report


def _validate_scene_job(job: tuple) -> ValidationReport:
    return _validate_scene(*job)


def validate_dataset(root: Path, split: str = "test", geometry: bool = True, every: int = 1, workers: int = 1,
                     progress: bool = False) -> ValidationReport:
    """Check a BOP dataset; ``every`` checks geometry on every n-th image (format is always fully checked);
    scenes are checked in ``workers`` processes."""
    layout = DatasetLayout(Path(root), split)
    report = ValidationReport(layout.root)
    try:
        cam = read_camera_json(layout.camera_json)
    except BopFormatError as exc:
        report.add(str(exc))
        return report
    try:
        infos = read_models_info(layout.models_dir / "models_info.json")
    except BopFormatError as exc:
        report.add(str(exc))
        infos = {}
    verts: dict[int, np.ndarray] = {}
    for obj_id in infos:
        try:
            verts[obj_id] = surface_points(read_ply(model_path(layout.models_dir, obj_id)))
        except BopFormatError as exc:
            report.add(str(exc))
    stray = [p.name for p in layout.split_dir.iterdir() if not p.name.isdigit()] if layout.split_dir.is_dir() else []
    for name in stray:
        report.add(f"{layout.split_dir / name}: not a scene folder (an unfinished scene?)")
    scene_ids = layout.scene_ids()
    if not scene_ids:
        report.add(f"{layout.split_dir}: no scenes")
    jobs = [(layout, sid, cam, infos, verts, geometry, every) for sid in scene_ids]
    if workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            parts = list(tqdm(pool.imap(_validate_scene_job, jobs), total=len(jobs), desc="validate",
                              unit="sc", disable=not progress))
    else:
        parts = [_validate_scene_job(j) for j in tqdm(jobs, desc="validate", unit="sc", disable=not progress)]
    for part in parts:
        report.problems += part.problems
        report.scenes += part.scenes
        report.images += part.images
        report.instances += part.instances
    if layout.targets_json.is_file():
        try:
            read_targets(layout.targets_json)
        except BopFormatError as exc:
            report.add(str(exc))
    else:
        report.add(f"{layout.targets_json}: file is missing")
    return report
