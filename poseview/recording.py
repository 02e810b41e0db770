"""3D timeline views of a dataset scene in rerun (``synth view``; ``tracker view`` adds its layers through
:class:`SceneView`): the camera (frustum, pose over time, RGB, depth, visible masks as segmentation), the object
meshes at their ground-truth world poses, the occluder boxes and the camera path, on the timelines ``frame``
(the BOP ``im_id``) and ``time`` (seconds). Meshes are logged once per layer and object (static), poses per frame
(``InstancePoses3D``), so a file grows with the frames, not with the mesh sizes.

``rerun`` (the optional extra ``viewer``) is imported only here, inside the functions that need it."""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from posebop.errors import BopFormatError
from posebop.images import read_mask
from posebop.layout import DEFAULT_FPS, DatasetLayout
from posebop.models import PlyMesh, model_path, read_ply
from posebop.results import Estimate, ReadReport, read_results, summarize_problems, unknown_id_problem
from posebop.scene import CameraFrame, foreign_camera_path, read_camera_json, read_scene_camera, read_scene_gt
from posecore.errors import UserError
from posecore.lazy import lazy_module

cv2 = lazy_module("cv2")  # imported on first use (its import sets LD_LIBRARY_PATH)

GT_COLOR = (200, 200, 200)
ESTIMATE_COLOR = (230, 40, 40)
TRACKED_COLOR = (40, 220, 60)
OCCLUDER_COLOR = (120, 120, 220)

# Entity paths (tests and the README name them).
WORLD = "world"
CAMERA = "world/camera"
IMAGE = "world/camera/image"
CAMERA_PATH = "world/camera_path"
OCCLUDERS = "world/occluders"

FRAME_TIMELINE = "frame"
TIME_TIMELINE = "time"


def _rerun():
    try:
        import rerun as rr
    except ImportError:
        raise UserError("the view commands need rerun: pip install 'temporal-pose[viewer]' "
                        "(or rerun-sdk from requirements.lock)") from None
    return rr


def obj_name(obj_id: int) -> str:
    return f"obj_{obj_id:06d}"


def layer_path(layer: str, obj_id: int) -> str:
    """Where the mesh of ``obj_id`` of a layer (``gt``, ``estimates``, ``tracked``) lives."""
    return f"{WORLD}/{layer}/{obj_name(obj_id)}"


@dataclass
class SceneView:
    """One scene of a dataset being logged to a rerun recording ``rec``: its cameras (``im_id -> CameraFrame``),
    world-from-camera poses and timestamps per frame, and the meshes read so far."""

    rec: Any
    layout: DatasetLayout
    scene_id: int
    cams: Mapping[int, CameraFrame]
    T_wc: Mapping[int, np.ndarray]
    times: Mapping[int, float]
    models_info_ids: frozenset[int]
    meshes: dict[int, PlyMesh] = field(default_factory=dict)
    logged_layers: set[tuple[str, int]] = field(default_factory=set)

    @property
    def frames(self) -> list[int]:
        return sorted(self.cams)

    def mesh(self, obj_id: int) -> PlyMesh | None:
        if obj_id not in self.meshes:
            path = model_path(self.layout.models_dir, obj_id)
            if not path.is_file():
                return None
            self.meshes[obj_id] = read_ply(path)  # metres (read_ply converts the BOP millimetres)
        return self.meshes[obj_id]

    def set_frame(self, im_id: int) -> None:
        self.rec.set_time(FRAME_TIMELINE, sequence=int(im_id))
        self.rec.set_time(TIME_TIMELINE, duration=float(self.times[im_id]))

    def log_layer_mesh(self, layer: str, obj_id: int, color: tuple[int, int, int] | None) -> bool:
        """Log the mesh of ``obj_id`` once (static) for ``layer``: textured when ``color`` is None and the model
        has a texture, else in ``color``. False when the dataset has no model of ``obj_id``."""
        if (layer, obj_id) in self.logged_layers:
            return True
        mesh = self.mesh(obj_id)
        if mesh is None:
            return False
        rr = _rerun()
        kwargs: dict[str, Any] = {"vertex_positions": mesh.vertices, "triangle_indices": mesh.faces}
        if mesh.normals is not None:
            kwargs["vertex_normals"] = mesh.normals
        if color is None and mesh.uv is not None and mesh.texture_file is not None and mesh.texture_file.is_file():
            kwargs["vertex_texcoords"] = mesh.uv
            kwargs["albedo_texture"] = cv2.cvtColor(cv2.imread(str(mesh.texture_file)), cv2.COLOR_BGR2RGB)
        elif color is None and mesh.colors is not None:
            kwargs["vertex_colors"] = mesh.colors
        else:
            kwargs["albedo_factor"] = [*(color or GT_COLOR), 255]
        self.rec.log(layer_path(layer, obj_id), rr.Mesh3D(**kwargs), static=True)
        self.logged_layers.add((layer, obj_id))
        return True

    def log_poses(self, layer: str, poses: Mapping[int, Sequence[np.ndarray]], objects: Sequence[int],
                  color: tuple[int, int, int] | None, labels: Mapping[int, Sequence[str]] | None = None) -> None:
        """At the current frame, the world poses (4x4) of each object of ``objects`` in ``layer``: one mesh
        instance per pose, none for an object absent at this frame; labelled points at their origins."""
        rr = _rerun()
        for obj_id in objects:
            if not self.log_layer_mesh(layer, obj_id, color):
                continue
            Ts = np.asarray(poses.get(obj_id, []), dtype=np.float64).reshape(-1, 4, 4)
            if len(Ts):
                self.rec.log(layer_path(layer, obj_id), rr.InstancePoses3D(translations=Ts[:, :3, 3],
                                                                          mat3x3=Ts[:, :3, :3]))
            else:  # no instance: a zero-scaled one (an empty list draws the mesh once at the origin)
                self.rec.log(layer_path(layer, obj_id), rr.InstancePoses3D(translations=[[0.0, 0.0, 0.0]],
                                                                          scales=[[0.0, 0.0, 0.0]]))
        if labels is not None:
            centers = [T[:3, 3] for obj_id in objects for T in poses.get(obj_id, [])]
            texts = [s for obj_id in objects for s in labels.get(obj_id, [])]
            self.rec.log(f"{WORLD}/{layer}/labels",
                         rr.Points3D(np.asarray(centers, dtype=np.float64).reshape(-1, 3), labels=texts,
                                     colors=[color or GT_COLOR], radii=[0.004], show_labels=True))


def _world_from_camera(cam: CameraFrame) -> np.ndarray:
    return np.linalg.inv(cam.T_cw) if cam.T_cw is not None else np.eye(4)


def check_scene(layout: DatasetLayout, scene_id: int) -> None:
    """BopFormatError naming the split folder when the dataset has no scene ``scene_id``."""
    layout.select_scenes([scene_id])


def check_estimates(path: Path, estimates: Sequence[Estimate], report: ReadReport, view: SceneView) -> list[Estimate]:
    """The estimates of the viewed scene; BopFormatError naming ``path`` and the line of the first estimate that
    is not of this dataset (another scene id, image or object: a results file of another dataset)."""
    images = {sid: () for sid in view.layout.scene_ids()}
    images[view.scene_id] = tuple(view.cams)
    for e, line in zip(estimates, report.kept_lines or [None] * len(estimates), strict=True):
        why = unknown_id_problem(e, images, view.models_info_ids)
        if why is not None and (e.scene_id != view.scene_id and e.scene_id in images):
            continue  # another scene of this dataset: not viewed
        if why is not None:
            where = f"line {line}: " if line is not None else ""
            raise BopFormatError(f"{path}: {where}{why} of {view.layout.split_dir}: a results file of another "
                                 "dataset?")
    return [e for e in estimates if e.scene_id == view.scene_id]  # none is fine: a tracker may output nothing


def read_scene_estimates(path: Path, view: SceneView) -> list[Estimate]:
    """The estimates of a results CSV in the viewed scene (:func:`check_estimates`); rows that cannot be used (a
    NaN pose, a malformed field) are skipped and said so, with how many and why, as every reader of the project
    does."""
    estimates, report = read_results(Path(path), strict=False)
    if report.skipped:
        logging.getLogger("poseview").warning("%s: skipped %d of %d rows:\n  %s", path, report.skipped,
                                             len(estimates) + report.skipped,
                                             "\n  ".join(summarize_problems(report.problems)))
    _check_sidecar(Path(path), len(estimates) + report.skipped, view)
    return check_estimates(Path(path), estimates, report, view)


def _check_sidecar(path: Path, rows: int, view: SceneView) -> None:
    """BopFormatError when the CSV's sidecar (if any, and readable) records the viewed scene with other images or
    another camera path: the estimates of another dataset with the same image ids."""
    from posebop.formats.sidecar import read_sidecar, sidecar_path

    sp = sidecar_path(path)
    if not sp.is_file():
        return
    try:
        side = read_sidecar(sp, n_rows=rows)
    except BopFormatError:
        return  # an unusable sidecar is ignored by the viewers (they draw poses only)
    fr = side.frames.get(view.scene_id)
    why = foreign_camera_path(view.cams, fr.im_id, fr.T_wc) if fr is not None else None
    if why is not None:
        raise BopFormatError(f"{sp}: frames of scene {view.scene_id}: {why}: the estimates of another dataset?")


def _downscaled(image: np.ndarray, k: int, nearest: bool) -> np.ndarray:
    h, w = image.shape[:2]
    return cv2.resize(image, (max(1, w // k), max(1, h // k)),
                      interpolation=cv2.INTER_NEAREST if nearest else cv2.INTER_AREA)


def _log_static_scene(view: SceneView) -> None:
    rr = _rerun()
    rec = view.rec
    # the generator's world is z-up (MuJoCo); the camera is OpenCV (x right, y down, z forward)
    rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    path = np.array([view.T_wc[i][:3, 3] for i in view.frames])
    rec.log(CAMERA_PATH, rr.LineStrips3D([path], colors=[(250, 200, 40)], radii=[0.002]), static=True)
    infos = view.models_info_ids
    rec.log(IMAGE, rr.AnnotationContext([rr.AnnotationInfo(id=0, label="background", color=(0, 0, 0))] +
                                        [rr.AnnotationInfo(id=i, label=obj_name(i)) for i in sorted(infos)]),
            static=True)


def open_scene_view(rec: Any, dataset: Path, scene_id: int, split: str = "test", fps: float = DEFAULT_FPS) -> SceneView:
    """The :class:`SceneView` of one scene (cameras, world poses of the camera, timestamps); BopFormatError for
    an unknown scene or a missing file."""
    from posebop.models import read_models_info

    layout = DatasetLayout(Path(dataset), split)
    check_scene(layout, scene_id)
    cams = read_scene_camera(layout.scene_file(scene_id, "scene_camera.json"))
    if not cams:
        raise BopFormatError(f"{layout.scene_file(scene_id, 'scene_camera.json')}: no images")
    infos = read_models_info(layout.models_info)
    times = {i: i / fps for i in cams}
    extra_path = layout.scene_h5(scene_id)
    if extra_path.is_file():
        from posebop.formats.scene_extra import read_scene_extra

        extra = read_scene_extra(extra_path)
        times = {i: float(extra.timestamps[i]) if i < extra.frames else i / fps for i in cams}
    return SceneView(rec, layout, scene_id, cams, {i: _world_from_camera(c) for i, c in cams.items()}, times,
                     frozenset(infos))


def log_dataset_scene(view: SceneView, downscale: int = 1,
                      per_frame: Callable[[int], None] | None = None,
                      progress: Callable[[int, int], None] | None = None) -> int:
    """Log the scene of ``view``: static parts once, then per frame the camera, its images, the GT poses and
    occluders, and ``per_frame(im_id)`` (the tracker's layers). Returns the frames logged."""
    rr = _rerun()
    rec, layout, sid = view.rec, view.layout, view.scene_id
    gt = read_scene_gt(layout.scene_file(sid, "scene_gt.json"))
    intr = read_camera_json(layout.camera_json) if layout.camera_json.is_file() else None
    gt_objects = sorted({g.obj_id for insts in gt.values() for g in insts})
    _log_static_scene(view)
    extra = None
    if layout.scene_h5(sid).is_file():
        from posebop.formats.scene_extra import read_scene_extra

        extra = read_scene_extra(layout.scene_h5(sid))
    boxes = extra is not None and extra.occluder_T_wb is not None and extra.occluder_half_size is not None
    frames = view.frames
    for n, im_id in enumerate(frames):
        view.set_frame(im_id)
        cam = view.cams[im_id]
        T_wc = view.T_wc[im_id]
        rec.log(CAMERA, rr.Transform3D(translation=T_wc[:3, 3], mat3x3=T_wc[:3, :3]))
        rgb_path = layout.rgb(sid, im_id)
        K = np.array(cam.K, dtype=np.float64)
        if downscale > 1:
            K = K.copy()
            K[:2] /= downscale
        size = None
        if rgb_path.is_file():
            if downscale > 1:
                rgb = cv2.cvtColor(cv2.imread(str(rgb_path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
                rgb = _downscaled(rgb, downscale, nearest=False)
                size = rgb.shape[1], rgb.shape[0]
                rec.log(f"{IMAGE}/rgb", rr.Image(rgb))
            else:  # the PNG as it is: no decoding, the file's compression
                rec.log(f"{IMAGE}/rgb", rr.EncodedImage(path=rgb_path, media_type="image/png"))
        if size is None and intr is not None:
            size = intr.width // downscale, intr.height // downscale
        rec.log(IMAGE, rr.Pinhole(image_from_camera=K, resolution=list(size) if size else None,
                                  camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1))
        depth_path = layout.depth(sid, im_id)
        if depth_path.is_file():
            units_per_metre = 1000.0 / cam.depth_scale  # BOP: depth_mm = value * depth_scale
            if downscale > 1:
                depth = _downscaled(cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED), downscale, nearest=True)
                rec.log(f"{IMAGE}/depth", rr.DepthImage(depth, meter=units_per_metre))
            else:
                rec.log(f"{IMAGE}/depth", rr.EncodedDepthImage(depth_path.read_bytes(), media_type="image/png",
                                                               meter=units_per_metre))
        insts = gt.get(im_id, [])
        seg = None
        for gt_id, g in enumerate(insts):
            mask_path = layout.mask_visib(sid, im_id, gt_id)
            if mask_path.is_file():
                mask = read_mask(mask_path)
                if seg is None:
                    seg = np.zeros(mask.shape, np.uint16)
                seg[mask] = g.obj_id
        if seg is not None:
            rec.log(f"{IMAGE}/segmentation",
                    rr.SegmentationImage(_downscaled(seg, downscale, nearest=True) if downscale > 1 else seg,
                                         opacity=0.5))
        poses: dict[int, list[np.ndarray]] = {}
        for g in insts:
            poses.setdefault(g.obj_id, []).append(T_wc @ g.T_co)
        view.log_poses("gt", poses, gt_objects, None)
        if boxes:
            present = extra.occluder_present[im_id] if extra.occluder_present is not None else \
                np.ones(len(extra.occluder_half_size), bool)
            Tb = extra.occluder_T_wb[im_id][present]
            rec.log(OCCLUDERS, rr.Boxes3D(centers=Tb[:, :3, 3], half_sizes=extra.occluder_half_size[present],
                                          quaternions=[_quaternion(T[:3, :3]) for T in Tb],
                                          colors=[OCCLUDER_COLOR], fill_mode="solid"))
        if per_frame is not None:
            per_frame(im_id)
        if progress is not None:
            progress(n + 1, len(frames))
    return len(frames)


def _quaternion(R: np.ndarray):
    from scipy.spatial.transform import Rotation

    rr = _rerun()
    return rr.Quaternion(xyzw=Rotation.from_matrix(R).as_quat())


def quaternions_xyzw(Rs: np.ndarray) -> np.ndarray:
    """(n, 4) xyzw quaternions of the rotation matrices ``Rs`` (n, 3, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(Rs).reshape(-1, 3, 3)).as_quat().reshape(-1, 4)


def add_view_options(p: argparse.ArgumentParser) -> None:
    """The options ``synth view`` and ``tracker view`` share."""
    p.add_argument("--scene", type=int, required=True, help="scene id")
    p.add_argument("--out", help="rerun recording to write (FILE.rrd; open it with 'rerun FILE.rrd')")
    p.add_argument("--spawn", action="store_true", help="also stream to a rerun viewer it starts (needs a display)")
    p.add_argument("--downscale", type=int, default=1, help="images at 1/K of their size (default 1: full)")
    p.add_argument("--split", default="test", help="dataset split folder (default test)")


def check_view_output(out: Path | None, spawn: bool) -> None:
    """UserError unless an output is given (``--out FILE.rrd`` or ``--spawn``) and ``--out`` can be written."""
    from posecore.cli import check_output_path

    if out is None and not spawn:
        raise UserError("give --out FILE.rrd or --spawn (or both)")
    if out is not None:
        if Path(out).suffix != ".rrd":
            raise UserError(f"--out {out}: the file name must end with .rrd")
        check_output_path(Path(out))


@contextmanager
def recording(app: str, out: Path | None, spawn: bool = False) -> Iterator[Any]:
    """A rerun recording written to ``out`` (through a temporary file renamed into place when the logging
    finished: no partial file after an error) and/or streamed to a spawned viewer."""
    rr = _rerun()
    rec = rr.RecordingStream(app)
    tmp = None
    sinks = []
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)  # as every other --out: missing folders are made
        fd, name = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".rrd.part", dir=out.parent if
                                    str(out.parent) else ".")
        os.close(fd)
        tmp = Path(name)
        sinks.append(rr.FileSink(str(tmp)))
    if spawn:
        rr.spawn(connect=False)
        sinks.append(rr.GrpcSink())
    rec.set_sinks(*sinks)
    try:
        yield rec
        rec.flush()
        rec.disconnect()
        if tmp is not None:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 is for the temporary name only
            os.replace(tmp, out)
            tmp = None
    finally:
        if tmp is not None:
            rec.disconnect()
            tmp.unlink(missing_ok=True)


def write_scene_view(dataset: Path, scene_id: int, out: Path | None, split: str = "test", downscale: int = 1,
                     spawn: bool = False, fps: float = DEFAULT_FPS,
                     progress: Callable[[int, int], None] | None = None) -> int:
    """``synth view``: log one dataset scene to ``out`` (.rrd) and/or a spawned viewer; the frames logged."""
    check_view_output(out, spawn)
    layout = DatasetLayout(Path(dataset), split)
    check_scene(layout, scene_id)
    with recording("synth_view", out, spawn) as rec:
        view = open_scene_view(rec, dataset, scene_id, split, fps)
        return log_dataset_scene(view, downscale, progress=progress)
