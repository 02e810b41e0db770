"""What the evaluation reads from a BOP dataset: models (models_eval/ when present, as bop_toolkit), camera, scene
files, targets, and depth images; missing files are named before any work starts.

Model data for the error functions is kept in millimetres (as bop_toolkit computes), render meshes in metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.jsonio import read_json
from posebop.layout import SCENE_FILES, DatasetLayout, missing_files_error
from posebop.models import ModelInfo, model_path, read_models_info, read_ply, symmetry_transformations
from posebop.scene import (
    CameraFrame,
    GtInfo,
    GtPose,
    Target,
    read_camera_json,
    read_scene_camera,
    read_scene_gt,
    read_scene_gt_info,
    read_targets,
    targets_from_gt,
)
from posecore.geometry import convex_hull_points


class DatasetError(BopFormatError):
    """A dataset lacks files (or has malformed ones) that the evaluation needs; the message lists them."""


def models_dir(root: Path) -> Path:
    """``models_eval/`` when the dataset has it (bop_toolkit's model_type='eval'), else ``models/``."""
    root = Path(root)
    return root / "models_eval" if (root / "models_eval" / "models_info.json").is_file() else root / "models"


@dataclass(frozen=True)
class EvalModel:
    """One object model for evaluation. ``pts_mm``: all vertices (mm); ``hull_mm``: convex-hull vertices (mm);
    ``syms_mm``: (s, 4, 4) symmetry transforms with translations in mm; ``vertices_m``/``faces``: render mesh."""

    obj_id: int
    info: ModelInfo
    diameter_mm: float
    pts_mm: np.ndarray
    hull_mm: np.ndarray
    syms_mm: np.ndarray
    vertices_m: np.ndarray
    faces: np.ndarray


def load_model(models_root: Path, info: ModelInfo) -> EvalModel:
    mesh = read_ply(model_path(models_root, info.obj_id))
    pts = mesh.vertices * 1000.0
    hull = convex_hull_points(pts)  # every vertex for a flat model
    syms = symmetry_transformations(info).copy()
    syms[:, :3, 3] *= 1000.0
    return EvalModel(info.obj_id, info, info.diameter * 1000.0, pts, hull, syms, mesh.vertices, mesh.faces)


@dataclass(frozen=True)
class SceneData:
    scene_id: int
    gt: dict[int, list[GtPose]]
    camera: dict[int, CameraFrame]
    gt_info: dict[int, list[GtInfo]]


@dataclass
class EvalDataset:
    """A BOP dataset opened for evaluation (``root/split``)."""

    root: Path
    split: str = "test"
    _image_ids: dict[int, set[int]] = field(default_factory=dict, init=False, repr=False)
    _scenes: dict[int, SceneData] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        self.layout = DatasetLayout(self.root, self.split)
        self.models_root = models_dir(self.root)

    def check(self, scene_ids: list[int] | None = None, need_depth: bool = True, need_targets: bool = False,
              limit: int = 5) -> list[int]:
        """Check that every needed file exists; returns the scene ids. Raises DatasetError naming what is missing
        (on one line: the first ``limit`` paths and a count)."""
        try:
            scene_ids = self.layout.select_scenes(scene_ids)
        except BopFormatError as exc:
            raise DatasetError(str(exc)) from None
        files = [self.layout.camera_json, self.models_root / "models_info.json"]
        if need_targets:
            files.append(self.layout.targets_json)
        missing = self.layout.missing_files(scene_ids, SCENE_FILES, files)
        if not missing:
            for obj_id in self.models_info():
                if not model_path(self.models_root, obj_id).is_file():
                    missing.append(model_path(self.models_root, obj_id))
            if need_depth:
                for sid in scene_ids:
                    for im_id in sorted(self.image_ids(sid)):
                        p = self.layout.depth(sid, im_id)
                        if not p.is_file():
                            missing.append(p)
        if missing:
            err = missing_files_error(missing, "for evaluation", limit)
            raise DatasetError(str(err))
        return list(scene_ids)

    def models_info(self) -> dict[int, ModelInfo]:
        if not hasattr(self, "_models_info"):
            self._models_info = read_models_info(self.models_root / "models_info.json")
        return self._models_info

    def camera(self):
        return read_camera_json(self.layout.camera_json)

    def load_models(self, obj_ids: list[int] | None = None) -> dict[int, EvalModel]:
        infos = self.models_info()
        ids = sorted(infos) if obj_ids is None else sorted(set(obj_ids) & set(infos))
        return {i: load_model(self.models_root, infos[i]) for i in ids}

    def image_ids(self, scene_id: int) -> set[int]:
        """The image ids of a scene (the keys of its ``scene_gt.json``), read once; the poses are parsed only by
        :meth:`scene`, for the scenes scored (a whole dataset's GT poses cost ~1 s per call otherwise)."""
        ids = self._image_ids
        if scene_id not in ids:
            path = self.layout.scene_file(scene_id, "scene_gt.json")
            data = read_json(path)
            try:
                ids[scene_id] = {int(k) for k in data}
            except (TypeError, ValueError) as exc:
                raise BopFormatError(f"{path}: keys must be image ids ({exc})") from exc
        return ids[scene_id]

    def scene(self, scene_id: int) -> SceneData:
        """A scene's GT poses, cameras and GT info, parsed once per EvalDataset (the targets and the scoring of
        one evaluation read them both)."""
        scenes = self._scenes
        if scene_id not in scenes:
            scenes[scene_id] = self._read_scene(scene_id)
        return scenes[scene_id]

    def _read_scene(self, scene_id: int) -> SceneData:
        lay = self.layout
        gt = read_scene_gt(lay.scene_file(scene_id, "scene_gt.json"))
        cam = read_scene_camera(lay.scene_file(scene_id, "scene_camera.json"))
        info = read_scene_gt_info(lay.scene_file(scene_id, "scene_gt_info.json"))
        for im_id, insts in gt.items():
            if im_id not in cam:
                raise DatasetError(f"{lay.scene_file(scene_id, 'scene_camera.json')}: image {im_id} is missing")
            if len(info.get(im_id, [])) != len(insts):
                raise DatasetError(f"{lay.scene_file(scene_id, 'scene_gt_info.json')}: image {im_id} has "
                                   f"{len(info.get(im_id, []))} entries for {len(insts)} GT instances")
        return SceneData(scene_id, gt, cam, info)

    def targets(self, mode: str, scene_ids: list[int], visib_min: float) -> dict[int, list[Target]]:
        """Targets per scene. ``mode='all'``: every GT instance with visib_fract >= visib_min in every image (the
        paper's setting); ``'bop19'``: ``test_targets_bop19.json`` (restricted to ``scene_ids``)."""
        if mode == "bop19":
            out: dict[int, list[Target]] = {s: [] for s in scene_ids}
            for t in read_targets(self.layout.targets_json):
                if t.scene_id in out:
                    out[t.scene_id].append(t)
            return out
        if mode != "all":
            raise ValueError(f"unknown targets mode '{mode}' (bop19 or all)")
        out = {}
        for sid in scene_ids:
            sc = self.scene(sid)
            out[sid] = targets_from_gt(sid, sc.gt, sc.gt_info, visib_min)
        return out
