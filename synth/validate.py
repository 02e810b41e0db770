"""``synth validate``: checks that a folder is a complete, self-consistent BOP dataset.

Format: every file present and parseable, fields and types right, image sizes and K as in camera.json, one
mask pair and one gt_info record per GT instance. Consistency: ``mask_visib`` inside ``mask``; gt_info pixel
counts equal the masks; model vertices projected with the GT pose land in the mask; visible vertices agree with
the depth image (nothing in front of the observed surface, some vertex on it), which catches a wrong pose;
depth present wherever ``mask_visib`` is set (0 = no surface, never on a visible object) and ``px_count_valid``
as the depth and mask give it; the model centre projects into its mask's box. Camera poses: ``cam_R/t_w2c`` equal
the ``T_wc`` of ``scene_extra.h5`` when there is one (and the implied object poses its ``T_wo``), and, from the
JSON alone, every instance's world pose ``T_wo = inv(T_w2c) T_co`` follows a path without jumps over the
images (constant for a static object), which catches swapped or wrong camera poses.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from posebop.errors import BopFormatError
from posebop.formats.scene_extra import read_scene_extra
from posebop.images import read_depth, read_mask, read_rgb
from posebop.layout import SCENE_FILES, DatasetLayout
from posebop.models import model_path, read_models_info, read_ply
from posebop.scene import GtInfo, read_camera_json, read_scene_camera, read_scene_gt, read_scene_gt_info, read_targets
from posecore.geometry import invert

# A visible point may lie up to bop_toolkit's visibility delta (15 mm) behind the surface that is seen (e.g. where
# two moving objects interpenetrate), so "some visible point is on the seen surface" is checked with that delta.
DEPTH_TOL = 0.015  # m
MIN_POINTS = 20  # visible surface points needed before the depth checks say anything
MASK_FRACTION_MIN = 0.98
# A surface point whose pixel is on the image's first or last row or column has neighbours outside the image, where
# the mask is unknown (not empty): a grazing silhouette that only touches the border (measured on SynthHOPE,
# visibility 0.001-0.008: a point at v = 479.48 rounds into row 479, whose mask, sampled at v = 479.0, ends 2-4 px
# before it; row 480 would hold it) is no pose/mask disagreement, so the outside counts as "in the mask".
# scene_extra.h5 and the JSON poses hold the same float64 numbers (mm in JSON): any real disagreement is far above
H5_POSE_TOL_M, H5_POSE_TOL_RAD = 1e-4, 1e-4
# A world-pose jump (a frame off the path of its neighbours): the distance of a frame's implied object position
# from the midpoint of its neighbours (second difference; extrapolated at the ends) exceeds JUMP_FLOOR_M plus
# the larger of JUMP_FACTOR x the object's typical step nearby and CHORD_FACTOR x half the step across the frame.
# Smooth motion gives |acceleration| dt^2 / 2 (< 1 mm at 30 fps for a few m/s^2); a velocity that changes at
# once (DMP segments start moving within a frame) gives at most half the step across (a kink, not a spike);
# a camera pose from another image moves every object there by the camera's motion between the two images.
JUMP_FLOOR_M = 0.003
JUMP_FACTOR = 3.0
CHORD_FACTOR = 2.0
JUMP_WINDOW = 5  # steps each side that give the typical step
CENTRE_MARGIN = 0.1  # of the mask box size, plus 2 px
MAX_FRAMES_LISTED = 5
NO_BOX = (-1, -1, -1, -1)  # bop_toolkit's box of an empty mask
# Edge pixels without depth an instance may have (render ties, see silhouette_edge): measured at most 1 per
# instance over SynthHOPEDynamic's 25974; up to 2, or 5 % of its edge, pass
EDGE_TIES_MIN, EDGE_TIES_FRACTION = 2, 0.05


def silhouette_edge(mask: np.ndarray) -> np.ndarray:
    """Pixels of ``mask`` with a 4-neighbour outside it (the image border is not an edge: the silhouette may go on).

    The scene depth and the object-alone mask come from two renders with different projection matrices (full
    image and a crop window): a pixel centre that lies on the silhouette's edge can fall inside one and outside
    the other. Measured on SynthHOPEDynamic (46 such pixels, one per instance at most, against the empty
    background): every one lies within 0.003 px of the projected mesh edge, so a mask_visib pixel without depth
    there is that tie, not a lost depth; inside the silhouette it still is."""
    pad = np.pad(mask, 1, constant_values=True)
    inner = pad[:-2, 1:-1] & pad[2:, 1:-1] & pad[1:-1, :-2] & pad[1:-1, 2:]
    return mask & ~inner


@dataclass
class ValidationReport:
    root: Path
    problems: list[str] = field(default_factory=list)
    scenes: int = 0
    images: int = 0
    instances: int = 0
    note: str = ""  # a line printed under the head (what was not checked, and why)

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
        return "\n".join([head, *([f"  note: {self.note}"] if self.note else []), *("  - " + p for p in shown), *more])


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
                    mask: np.ndarray, visib: np.ndarray, near_depth: np.ndarray | None) -> None:
    """``near_depth``: the depth image with 0 (no surface) replaced by +inf; None: the depth is not the exact
    render (an imperfect camera), so it is not compared with the pose."""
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
    frac = _neighbourhood(mask, v, u, True).any(axis=0).mean()
    if frac < MASK_FRACTION_MIN:
        report.add(f"{where}: only {frac:.0%} of the projected model surface points fall in the mask (pose and "
                   "mask disagree)")
    core = _neighbourhood(visib, v, u, False).all(axis=0)
    if near_depth is not None and core.sum() >= 3:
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


def pose_track_jumps(p_w: np.ndarray) -> np.ndarray:
    """Jump size (m) per frame of a track of world positions ``p_w`` (F, 3), 0 where the frame fits the path
    of its neighbours (see ``JUMP_FLOOR_M``). A track of fewer than 3 frames has no jumps."""
    p = np.asarray(p_w, float)
    F = len(p)
    out = np.zeros(F)
    if F < 3:
        return out
    resid, across = np.zeros(F), np.zeros(F)
    resid[1:-1] = np.linalg.norm(p[1:-1] - 0.5 * (p[:-2] + p[2:]), axis=1)
    across[1:-1] = 0.5 * np.linalg.norm(p[2:] - p[:-2], axis=1)
    resid[0] = np.linalg.norm(p[0] - 2 * p[1] + p[2])
    resid[-1] = np.linalg.norm(p[-1] - 2 * p[-2] + p[-3])
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)  # step j: frame j -> j + 1
    across[0], across[-1] = steps[1], steps[-2]  # the next step inwards
    for t in range(F):
        # the typical step near t, without the steps that touch t (a wrong frame makes those large)
        near = [j for j in range(max(t - JUMP_WINDOW, 0), min(t + JUMP_WINDOW, F - 1)) if j not in (t - 1, t)]
        typical = float(np.median(steps[near])) if near else 0.0
        if resid[t] > JUMP_FLOOR_M + max(JUMP_FACTOR * typical, CHORD_FACTOR * across[t]):
            out[t] = resid[t]
    return out


def _frames_text(im_ids: list[int]) -> str:
    shown = ", ".join(map(str, im_ids[:MAX_FRAMES_LISTED]))
    return shown + (f" and {len(im_ids) - MAX_FRAMES_LISTED} more" if len(im_ids) > MAX_FRAMES_LISTED else "")


def _check_camera_poses(report: ValidationReport, layout: DatasetLayout, sid: int, gt: dict, cams: dict) -> None:
    """Camera poses against scene_extra.h5 (when present) and against the world paths of the objects."""
    im_ids = [i for i in sorted(gt) if i in cams and cams[i].T_cw is not None]
    if not im_ids:
        return
    T_cw = np.stack([cams[i].T_cw for i in im_ids])
    T_wc = np.stack([invert(T) for T in T_cw])
    h5_path = layout.scene_h5(sid)
    if h5_path.is_file():
        _check_against_h5(report, h5_path, sid, im_ids, gt, T_cw, T_wc)
    ids = [tuple(g.obj_id for g in gt[i]) for i in im_ids]
    if len(set(ids)) != 1 or not ids[0]:
        return  # instances are matched across images by their gt index only when every image lists the same
    T_co = np.array([[g.T_co for g in gt[i]] for i in im_ids])  # (F, n, 4, 4)
    p_w = np.einsum("fij,fnj->fni", T_wc[:, :3, :3], T_co[:, :, :3, 3]) + T_wc[:, None, :3, 3]
    jumps = np.stack([pose_track_jumps(p_w[:, n]) for n in range(p_w.shape[1])], axis=1)  # (F, n)
    bad = np.flatnonzero(jumps.max(axis=1) > 0)
    if len(bad):
        worst = 1000 * float(jumps.max())
        report.add(f"scene {sid} images {_frames_text([im_ids[k] for k in bad])}: object world poses "
                   f"(inv(cam_R/t_w2c) x cam_R/t_m2c) jump by up to {worst:.1f} mm in "
                   f"{int((jumps[bad] > 0).any(axis=0).sum())} of {jumps.shape[1]} instances (a camera pose from "
                   "another image, or a wrong object pose)")


def _check_against_h5(report: ValidationReport, h5_path: Path, sid: int, im_ids: list[int], gt: dict,
                      T_cw: np.ndarray, T_wc: np.ndarray) -> None:

    from posecore.geometry import rotation_angle

    try:
        extra = read_scene_extra(h5_path)
    except BopFormatError as exc:
        report.add(str(exc))
        return
    T_wc_h5, T_wo_h5 = extra.T_wc, extra.T_wo
    obj_ids = None if extra.obj_ids is None else [int(i) for i in extra.obj_ids]
    if max(im_ids) >= len(T_wc_h5):
        report.add(f"{h5_path}: T_wc has shape {T_wc_h5.shape}, not (images, 4, 4) for image ids up to "
                   f"{max(im_ids)}")
        return
    D = T_cw @ T_wc_h5[im_ids]  # identity where they agree
    dt, dr = np.linalg.norm(D[:, :3, 3], axis=1), rotation_angle(D[:, :3, :3])
    bad = np.flatnonzero((dt > H5_POSE_TOL_M) | (dr > H5_POSE_TOL_RAD))
    if len(bad):
        report.add(f"scene {sid} images {_frames_text([im_ids[k] for k in bad])}: cam_R/t_w2c differ from T_wc "
                   f"in scene_extra.h5 (up to {1000 * dt.max():.1f} mm, {np.degrees(dr.max()):.2f} deg)")
        return
    if T_wo_h5 is None or obj_ids is None or T_wo_h5.shape[:2] != (len(T_wc_h5), len(obj_ids)):
        return
    worst, bad_ims = 0.0, []
    for k, im_id in enumerate(im_ids):
        if [g.obj_id for g in gt[im_id]] != obj_ids:
            continue
        T_wo = T_wc[k] @ np.array([g.T_co for g in gt[im_id]])
        D = np.einsum("nij,njk->nik", np.array([invert(T) for T in T_wo_h5[im_id]]), T_wo)
        err_t = float(np.linalg.norm(D[:, :3, 3], axis=1).max())
        err_r = float(rotation_angle(D[:, :3, :3]).max())
        if err_t > H5_POSE_TOL_M or err_r > H5_POSE_TOL_RAD:
            bad_ims.append(im_id)
            worst = max(worst, err_t)
    if bad_ims:
        report.add(f"scene {sid} images {_frames_text(bad_ims)}: object world poses implied by scene_gt and "
                   f"scene_camera differ from T_wo in scene_extra.h5 (up to {1000 * worst:.1f} mm)")


def _check_centre_in_mask(report: ValidationReport, where: str, T_co: np.ndarray, K: np.ndarray,
                          mask: np.ndarray) -> None:
    """The model origin (its bounding-box centre) projects into the box of the full mask, coarsely; skipped
    when the mask touches the image border (truncated) or is empty."""
    H, W = mask.shape
    z = T_co[2, 3]
    if z <= 1e-3:
        return
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if not len(rows) or rows[0] == 0 or cols[0] == 0 or rows[-1] == H - 1 or cols[-1] == W - 1:
        return
    u = K[0, 0] * T_co[0, 3] / z + K[0, 2]
    v = K[1, 1] * T_co[1, 3] / z + K[1, 2]
    margin = 2 + CENTRE_MARGIN * max(rows[-1] - rows[0], cols[-1] - cols[0])
    if not (cols[0] - margin <= u <= cols[-1] + margin and rows[0] - margin <= v <= rows[-1] + margin):
        report.add(f"{where}: the model centre projects to ({u:.0f}, {v:.0f}), outside its mask "
                   f"(columns {cols[0]}-{cols[-1]}, rows {rows[0]}-{rows[-1]})")


def _check_mask_counts(report: ValidationReport, where: str, inf: GtInfo, mask: np.ndarray, visib: np.ndarray,
                      no_depth: np.ndarray | None, has_depth: np.ndarray | None) -> None:
    """The masks of one instance against its gt_info record and the image's depth: containment, pixel counts,
    boxes, visible fraction, visible pixels without depth (not with ``no_depth`` None: an imperfect camera's
    depth has holes, and ``px_count_valid`` counts the exact render's depth)."""
    if np.any(visib & ~mask):
        report.add(f"{where}: mask_visib has pixels outside mask")
    if int(visib.sum()) != inf.px_count_visib:
        report.add(f"{where}: px_count_visib {inf.px_count_visib} but mask_visib has {visib.sum()}")
    if int(mask.sum()) > inf.px_count_all:
        report.add(f"{where}: px_count_all {inf.px_count_all} is below the in-image mask {mask.sum()}")
    _check_boxes(report, where, inf, mask, visib)
    expect = inf.px_count_visib / inf.px_count_all if inf.px_count_all else 0.0
    if abs(inf.visib_fract - expect) > 1e-6:
        report.add(f"{where}: visib_fract {inf.visib_fract} != px_count_visib / px_count_all")
    if no_depth is None or has_depth is None:
        return
    lost = visib & no_depth
    if lost.any():
        edge = silhouette_edge(mask)
        ties = lost & edge
        # a tie of the two renders on the edge (see silhouette_edge), a pixel here and there: a depth lost
        # all along the edge (an eroded depth image) is still named
        if np.count_nonzero(ties) <= max(EDGE_TIES_MIN, EDGE_TIES_FRACTION * np.count_nonzero(edge)):
            lost &= ~edge
    visible_without_depth = int(np.count_nonzero(lost))
    valid = int(np.count_nonzero(mask & has_depth))
    if visible_without_depth:  # a visible object is a surface: 0 (none) there is a lost or blank depth
        report.add(f"{where}: {visible_without_depth} of {int(visib.sum())} mask_visib pixels have no "
                   "depth (0)")
    elif valid != inf.px_count_valid:
        report.add(f"{where}: px_count_valid {inf.px_count_valid} but the mask has {valid} pixels with "
                   "depth")


def _validate_scene(layout: DatasetLayout, sid: int, cam, infos: dict, verts: dict, geometry: bool,
                    every: int, exact_depth: bool = True) -> ValidationReport:
    """All checks of one scene, in a report of its own (scenes run in parallel); ``exact_depth`` False (a
    dataset made through an imperfect camera): the depth images are not checked against masks, poses and
    ``px_count_valid``."""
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
    if geometry:
        _check_camera_poses(report, layout, sid, gt, cams)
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
        near_depth = np.where(depth > 0, depth, np.inf) if exact_depth else None
        no_depth = depth == 0 if exact_depth else None
        has_depth = ~no_depth if no_depth is not None else None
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
            _check_mask_counts(report, where, inf, mask, visib, no_depth, has_depth)
            if geometry:
                _check_centre_in_mask(report, where, inst.T_co, cam.K, mask)
            if check_geometry and inst.obj_id in verts:
                _check_instance(report, where, verts[inst.obj_id], inst.T_co, cam.K, mask, visib, near_depth)
    return report


def _mask_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    """``[x, y, max - min, max - min]`` of a mask's pixels (bop_toolkit's calc_2d_bbox); -1s when empty."""
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return NO_BOX
    return int(xs.min()), int(ys.min()), int(xs.max() - xs.min()), int(ys.max() - ys.min())


def _check_boxes(report: ValidationReport, where: str, inf, mask: np.ndarray, visib: np.ndarray) -> None:
    """``bbox_visib`` is the box of ``mask_visib``; ``bbox_obj`` is -1s when nothing is visible (as bop_toolkit
    writes it) and otherwise holds the in-image part of ``mask`` (it also covers parts outside the image)."""
    box_visib = _mask_box(visib)
    if tuple(inf.bbox_visib) != box_visib:
        report.add(f"{where}: bbox_visib {list(inf.bbox_visib)} but mask_visib's box is {list(box_visib)}")
    if inf.px_count_visib == 0:
        if tuple(inf.bbox_obj) != NO_BOX:
            report.add(f"{where}: bbox_obj {list(inf.bbox_obj)} for an instance with no visible pixel "
                       "(bop_toolkit writes [-1, -1, -1, -1])")
        return
    x, y, w, h = _mask_box(mask)
    bx, by, bw, bh = inf.bbox_obj
    if w >= 0 and (bw < 0 or x < bx or y < by or x + w > bx + bw or y + h > by + bh):
        report.add(f"{where}: bbox_obj {list(inf.bbox_obj)} does not hold the mask's box {[x, y, w, h]}")


def _validate_scene_job(job: tuple) -> ValidationReport:
    return _validate_scene(*job)


def _made_with_sensor(root: Path) -> bool:
    """Whether the generator's record of the dataset (dataset_fingerprint.json, else dataset_config.yaml) says
    its images went through the imperfect camera (``scene.sensor.enabled``); False for other BOP datasets."""
    import json

    import yaml

    for name, load in (("dataset_fingerprint.json", lambda t: json.loads(t).get("config")),
                       ("dataset_config.yaml", yaml.safe_load)):
        path = root / name
        if path.is_file():
            try:
                cfg = load(path.read_text())
                return bool(cfg["scene"]["sensor"]["enabled"])
            except (ValueError, KeyError, TypeError, AttributeError, yaml.YAMLError):
                return False
    return False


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
    exact_depth = not _made_with_sensor(layout.root)
    if not exact_depth:
        report.note = ("made through an imperfect camera (scene.sensor): its depth images are not checked "
                       "against the masks, the poses and px_count_valid")
    jobs = [(layout, sid, cam, infos, verts, geometry, every, exact_depth) for sid in scene_ids]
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
