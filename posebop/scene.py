"""Per-scene BOP files: ``scene_gt.json``, ``scene_camera.json``, ``scene_gt_info.json``; ``camera.json``;
``test_targets_bop19.json``. Poses are 4x4 in metres here and millimetres on disk."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.jsonio import read_json, write_json
from posebop.poses import pose_from_bop, pose_to_bop
from posecore.geometry import pinhole_matrix


@dataclass(frozen=True)
class GtPose:
    """One ground-truth instance in one image: ``T_co`` maps model coordinates to camera (metres)."""

    obj_id: int
    T_co: np.ndarray


@dataclass(frozen=True)
class CameraFrame:
    """Intrinsics of one image and, when known, the world-to-camera transform ``T_cw`` (metres)."""

    K: np.ndarray
    depth_scale: float
    T_cw: np.ndarray | None = None


@dataclass(frozen=True)
class GtInfo:
    """bop_toolkit's per-instance visibility record. Boxes are ``[x, y, w, h]`` in pixels, -1s when empty."""

    bbox_obj: tuple[int, int, int, int]
    bbox_visib: tuple[int, int, int, int]
    px_count_all: int
    px_count_valid: int
    px_count_visib: int
    visib_fract: float

    def to_json(self) -> dict:
        return {
            "bbox_obj": list(self.bbox_obj),
            "bbox_visib": list(self.bbox_visib),
            "px_count_all": int(self.px_count_all),
            "px_count_valid": int(self.px_count_valid),
            "px_count_visib": int(self.px_count_visib),
            "visib_fract": float(self.visib_fract),
        }


@dataclass(frozen=True)
class CameraIntrinsics:
    """Dataset-level ``camera.json``."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float

    @property
    def K(self) -> np.ndarray:
        return pinhole_matrix(self.fx, self.fy, self.cx, self.cy)


def _int_keys(data: Mapping, path: Path) -> dict[int, object]:
    try:
        return {int(k): v for k, v in data.items()}
    except (ValueError, AttributeError) as exc:
        raise BopFormatError(f"{path}: keys must be image ids ({exc})") from exc


def _field(entry: Mapping, key: str, path: Path, where: str, length: int | None = None):
    if not isinstance(entry, Mapping) or key not in entry:
        raise BopFormatError(f"{path}: {where}: missing field '{key}'")
    value = entry[key]
    if length is not None:
        try:
            arr = np.asarray(value, dtype=np.float64) if isinstance(value, list) else None
        except (TypeError, ValueError):  # not numbers, or ragged
            arr = None
        if arr is None or arr.size != length or not np.all(np.isfinite(arr)):
            raise BopFormatError(f"{path}: {where}: '{key}' must be {length} finite numbers")
    return value


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(entry: Mapping, key: str, path: Path, where: str) -> float | int:
    """A scalar numeric field: a JSON number (a string, list or boolean is refused naming the file and field)."""
    value = _field(entry, key, path, where)
    if not _is_number(value):
        raise BopFormatError(f"{path}: {where}: '{key}' must be a number, not {value!r}")
    return value


def write_scene_gt(path: Path, gt: Mapping[int, Sequence[GtPose]]) -> None:
    out = {}
    for im_id in sorted(gt):
        rows = []
        for inst in gt[im_id]:
            R, t = pose_to_bop(inst.T_co)
            rows.append({"cam_R_m2c": R, "cam_t_m2c": t, "obj_id": int(inst.obj_id)})
        out[str(im_id)] = rows
    write_json(path, out)


def read_scene_gt(path: Path) -> dict[int, list[GtPose]]:
    data = _int_keys(read_json(path), path)
    out: dict[int, list[GtPose]] = {}
    for im_id, rows in data.items():
        if not isinstance(rows, list):
            raise BopFormatError(f"{path}: image {im_id}: expected a list of instances")
        insts = []
        for gt_id, row in enumerate(rows):
            where = f"image {im_id}, gt {gt_id}"
            R = _field(row, "cam_R_m2c", path, where, 9)
            t = _field(row, "cam_t_m2c", path, where, 3)
            obj_id = _field(row, "obj_id", path, where)
            if not isinstance(obj_id, int):
                raise BopFormatError(f"{path}: {where}: 'obj_id' must be an integer")
            insts.append(GtPose(obj_id, pose_from_bop(R, t)))
        out[im_id] = insts
    return out


def write_scene_camera(path: Path, cams: Mapping[int, CameraFrame]) -> None:
    out = {}
    for im_id in sorted(cams):
        cam = cams[im_id]
        entry: dict = {"cam_K": np.asarray(cam.K, dtype=np.float64).reshape(9).tolist(),
                       "depth_scale": float(cam.depth_scale)}
        if cam.T_cw is not None:
            R, t = pose_to_bop(cam.T_cw)
            entry["cam_R_w2c"] = R
            entry["cam_t_w2c"] = t
        out[str(im_id)] = entry
    write_json(path, out)


def read_scene_camera(path: Path) -> dict[int, CameraFrame]:
    data = _int_keys(read_json(path), path)
    out = {}
    for im_id, entry in data.items():
        where = f"image {im_id}"
        K = np.asarray(_field(entry, "cam_K", path, where, 9), dtype=np.float64).reshape(3, 3)
        scale = float(_number(entry, "depth_scale", path, where))
        T_cw = None
        if "cam_R_w2c" in entry or "cam_t_w2c" in entry:
            T_cw = pose_from_bop(_field(entry, "cam_R_w2c", path, where, 9),
                                 _field(entry, "cam_t_w2c", path, where, 3))
        out[im_id] = CameraFrame(K, scale, T_cw)
    return out


def write_scene_gt_info(path: Path, info: Mapping[int, Sequence[GtInfo]]) -> None:
    write_json(path, {str(im_id): [i.to_json() for i in info[im_id]] for im_id in sorted(info)})


def read_scene_gt_info(path: Path) -> dict[int, list[GtInfo]]:
    data = _int_keys(read_json(path), path)
    out = {}
    for im_id, rows in data.items():
        insts = []
        for gt_id, row in enumerate(rows):
            where = f"image {im_id}, gt {gt_id}"
            insts.append(GtInfo(
                bbox_obj=tuple(int(v) for v in _field(row, "bbox_obj", path, where, 4)),
                bbox_visib=tuple(int(v) for v in _field(row, "bbox_visib", path, where, 4)),
                px_count_all=int(_number(row, "px_count_all", path, where)),
                px_count_valid=int(_number(row, "px_count_valid", path, where)),
                px_count_visib=int(_number(row, "px_count_visib", path, where)),
                visib_fract=float(_number(row, "visib_fract", path, where)),
            ))
        out[im_id] = insts
    return out


def write_camera_json(path: Path, cam: CameraIntrinsics) -> None:
    write_json(path, {"cx": cam.cx, "cy": cam.cy, "depth_scale": cam.depth_scale, "fx": cam.fx, "fy": cam.fy,
                      "height": cam.height, "width": cam.width})


def read_camera_json(path: Path) -> CameraIntrinsics:
    data = read_json(path)
    if not isinstance(data, Mapping):
        raise BopFormatError(f"{path}: expected an object with width, height, fx, fy, cx, cy")
    try:
        cam = CameraIntrinsics(width=int(data["width"]), height=int(data["height"]), fx=float(data["fx"]),
                               fy=float(data["fy"]), cx=float(data["cx"]), cy=float(data["cy"]),
                               depth_scale=float(data.get("depth_scale", 1.0)))
    except KeyError as exc:
        raise BopFormatError(f"{path}: key {exc} is missing (camera.json needs width, height, fx, fy, cx, "
                             "cy)") from None
    except (TypeError, ValueError) as exc:
        raise BopFormatError(f"{path}: width, height, fx, fy, cx, cy must be numbers ({exc})") from None
    values = (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.depth_scale)
    if not all(np.isfinite(values)) or min(cam.width, cam.height, cam.fx, cam.fy, cam.depth_scale) <= 0:
        raise BopFormatError(f"{path}: width, height, fx, fy, depth_scale must be finite and > 0, cx, cy finite")
    return cam


@dataclass(frozen=True)
class Target:
    """One entry of ``test_targets_bop19.json``."""

    scene_id: int
    im_id: int
    obj_id: int
    inst_count: int


def write_targets(path: Path, targets: Sequence[Target]) -> None:
    rows = sorted(targets, key=lambda t: (t.scene_id, t.im_id, t.obj_id))
    write_json(path, [{"im_id": t.im_id, "inst_count": t.inst_count, "obj_id": t.obj_id, "scene_id": t.scene_id}
                      for t in rows])


def read_targets(path: Path) -> list[Target]:
    data = read_json(path)
    if not isinstance(data, list):
        raise BopFormatError(f"{path}: expected a list of targets")
    try:
        return [Target(int(d["scene_id"]), int(d["im_id"]), int(d["obj_id"]), int(d["inst_count"])) for d in data]
    except (KeyError, TypeError, ValueError) as exc:
        raise BopFormatError(f"{path}: malformed target ({exc})") from exc


def scene_instances(targets: Sequence[Target]) -> dict[int, dict[int, int]]:
    """scene_id -> {obj_id: the most instances of that object any image of the scene lists}: what a targets
    list says each scene holds (not which instances each image shows)."""
    out: dict[int, dict[int, int]] = {}
    for t in targets:
        per = out.setdefault(t.scene_id, {})
        per[t.obj_id] = max(per.get(t.obj_id, 0), t.inst_count)
    return out


def targets_from_gt(scene_id: int, gt: Mapping[int, Sequence[GtPose]], info: Mapping[int, Sequence[GtInfo]],
                    visib_min: float = 0.1) -> list[Target]:
    """BOP19 targets: per image and object, the number of instances with ``visib_fract >= visib_min``."""
    targets = []
    for im_id in sorted(gt):
        counts: dict[int, int] = {}
        for inst, inf in zip(gt[im_id], info[im_id], strict=True):
            if inf.visib_fract >= visib_min:
                counts[inst.obj_id] = counts.get(inst.obj_id, 0) + 1
        targets += [Target(scene_id, im_id, o, n) for o, n in sorted(counts.items())]
    return targets


# A camera path recorded with a dataset's images (a sidecar's measured T_wc, a tracks file's) lies within its
# measurement noise of scene_camera.json's poses (hand-eye error: 2 mm by default); another dataset's camera, at
# the same image ids, is off by decimetres. 5 cm (median over the images) keeps 25x the default noise.
CAMERA_PATH_TOL_M = 0.05


def foreign_camera_path(cams: Mapping[int, CameraFrame], im_ids: Sequence[int], T_wc: np.ndarray) -> str | None:
    """Why a camera path ``T_wc`` (n, 4, 4, metres) over images ``im_ids`` is not this scene's (``cams``: its
    scene_camera.json), or None: an image the scene lacks, or a median camera position more than
    ``CAMERA_PATH_TOL_M`` from the scene's (images without ``cam_R/t_w2c`` are not compared)."""
    ids = [int(i) for i in im_ids]
    missing = [i for i in ids if i not in cams]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        return f"image {missing[0]}{more} not in this scene (it has {len(cams)} images)"
    pairs = [(T, cams[i].T_cw) for i, T in zip(ids, np.asarray(T_wc).reshape(-1, 4, 4), strict=True)
             if cams[i].T_cw is not None]
    if not pairs:
        return None
    # camera centre of T_cw: -R^T t
    offsets = [float(np.linalg.norm(T[:3, 3] + T_cw[:3, :3].T @ T_cw[:3, 3])) for T, T_cw in pairs]
    median = float(np.median(offsets))
    if median > CAMERA_PATH_TOL_M:
        return (f"its camera positions are {median:.3f} m (median) from scene_camera.json's, more than the "
                f"{CAMERA_PATH_TOL_M} m of a measured camera path")
    return None
