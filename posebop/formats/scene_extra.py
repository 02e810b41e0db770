"""``scene_extra.h5``: what a generated scene's BOP files lack (docs/formats.md). One per scene folder, written
by ``synth generate``; read by ``synth measure`` (measured camera, timestamps, blur), ``synth stats`` and
``synth validate``.

Metres, seconds, radians; ``T_ab`` maps frame b to frame a (``w`` world, ``c`` camera in OpenCV axes, ``o``
object model frame, ``b`` occluder box); twists are ``[omega; v]`` in the body frame, ``v`` the velocity of the
frame origin in body axes. ``n`` frames (index = BOP ``im_id``), ``m`` objects (index = BOP gt id), ``b``
occluder boxes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.formats import check_version

SCENE_EXTRA_FORMAT = "synth-scene-extra"
SCENE_EXTRA_VERSION = 1
KNOWN_VERSIONS = (1,)
CONVENTIONS = ("T_ab maps frame b to frame a, metres; OpenCV camera; twists [omega; v] in the body frame, v = "
               "origin velocity in body axes")

# dataset name -> (dtype, shape with "n" / "m" / "b" for the frame / object / box counts); in file order
_ARRAYS: dict[str, tuple[type, tuple]] = {
    "timestamps": (np.float64, ("n",)),
    "obj_ids": (np.int64, ("m",)),
    "T_wc": (np.float64, ("n", 4, 4)),
    "T_wc_measured": (np.float64, ("n", 4, 4)),
    "blurred": (np.bool_, ("n",)),
    "exposure_s": (np.float64, ("n",)),
    "occluder_T_wb": (np.float64, ("n", "b", 4, 4)),
    "occluder_present": (np.bool_, ("n", "b")),
    "occluder_half_size": (np.float64, ("b", 3)),
    "T_wo": (np.float64, ("n", "m", 4, 4)),
    "camera_twist": (np.float64, ("n", 6)),
    "object_twist": (np.float64, ("n", "m", 6)),
    "robot_joints": (np.float64, ("n", None)),
    "T_flange_cam": (np.float64, (4, 4)),
    "T_flange_cam_measured": (np.float64, (4, 4)),
}
REQUIRED = ("timestamps", "T_wc", "T_wo")


@dataclass(frozen=True)
class SceneExtra:
    """One ``scene_extra.h5``. Required: ``timestamps`` (n,) s, true camera poses ``T_wc`` (n, 4, 4) and object
    poses ``T_wo`` (n, m, 4, 4), world frame. Written by the generator, optional to a reader: ``obj_ids`` (m,)
    BOP ids; ``T_wc_measured`` (n, 4, 4) the camera pose a robot would report (true one + hand-eye / encoder
    errors); ``blurred`` (n,) and ``exposure_s`` (n,) s per frame (0 = sharp); ``occluder_T_wb`` (n, b, 4, 4),
    ``occluder_present`` (n, b), ``occluder_half_size`` (b, 3) m of the occluder boxes (absent without boxes);
    body twists ``camera_twist`` (n, 6) and ``object_twist`` (n, m, 6) (central differences, rad/s and m/s);
    robot camera paths only: ``robot_joints`` (n, joints) rad, hand-eye ``T_flange_cam`` and its measured
    ``T_flange_cam_measured`` (4, 4). Attributes: dataset ``seed``, ``scene_id``, ``scene_seed_entropy`` (the
    scene's ``SeedSequence`` entropy, as text), ``config_yaml`` (the resolved dataset configuration)."""

    timestamps: np.ndarray
    T_wc: np.ndarray
    T_wo: np.ndarray
    obj_ids: np.ndarray | None = None
    T_wc_measured: np.ndarray | None = None
    blurred: np.ndarray | None = None
    exposure_s: np.ndarray | None = None
    occluder_T_wb: np.ndarray | None = None
    occluder_present: np.ndarray | None = None
    occluder_half_size: np.ndarray | None = None
    camera_twist: np.ndarray | None = None
    object_twist: np.ndarray | None = None
    robot_joints: np.ndarray | None = None
    T_flange_cam: np.ndarray | None = None
    T_flange_cam_measured: np.ndarray | None = None
    seed: int | None = None
    scene_id: int | None = None
    scene_seed_entropy: str | None = None
    config_yaml: str | None = None
    version: int = SCENE_EXTRA_VERSION

    @property
    def frames(self) -> int:
        return len(self.timestamps)


_ATTRS = ("seed", "scene_id", "scene_seed_entropy", "config_yaml")


def write_scene_extra(path: Path, extra: SceneExtra) -> None:
    """Write ``extra`` (arrays with the dtypes they have; absent ones are left out). The same data gives the
    same bytes: no creation times, datasets and attributes in a fixed order."""
    import h5py

    with h5py.File(path, "w", track_order=True) as f:
        f.attrs["format"] = SCENE_EXTRA_FORMAT
        f.attrs["version"] = SCENE_EXTRA_VERSION
        if extra.seed is not None:
            f.attrs["seed"] = int(extra.seed)
        if extra.scene_id is not None:
            f.attrs["scene_id"] = int(extra.scene_id)
        for key in ("scene_seed_entropy", "config_yaml"):
            if getattr(extra, key) is not None:
                f.attrs[key] = str(getattr(extra, key))
        f.attrs["conventions"] = CONVENTIONS
        for name in _ARRAYS:
            value = getattr(extra, name)
            if value is not None:
                f.create_dataset(name, data=np.asarray(value), track_times=False)


def _check_shapes(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Every array has the shape of its entry in ``_ARRAYS``, with one n, m and b for the whole file."""
    sizes: dict[str, int] = {}
    for name, arr in arrays.items():
        want = _ARRAYS[name][1]
        ok = arr.ndim == len(want)
        for dim, w in zip(arr.shape, want, strict=False):
            if isinstance(w, str):
                ok = ok and sizes.setdefault(w, dim) == dim
            elif w is not None:
                ok = ok and dim == w
        if not ok:
            shown = "(" + ", ".join(str(w) if w is not None else "k" for w in want) + ("," if len(want) == 1 else "")
            raise BopFormatError(f"{path}: '{name}' has shape {arr.shape}, expected {shown}) with n = "
                                 f"{sizes.get('n', '?')} frames and m = {sizes.get('m', '?')} objects")


def read_scene_extra(path: Path) -> SceneExtra:
    """Read a ``scene_extra.h5`` (a file without ``format`` / ``version`` attributes, as written before they
    existed, is version 1). BopFormatError naming the file (and dataset) when it is not readable HDF5, another
    format or version, lacks a required dataset or has one of the wrong shape."""
    import h5py

    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    try:
        with h5py.File(path, "r") as h5:
            attrs = dict(h5.attrs)
            version = check_version(path, attrs.get("format"), attrs.get("version"), SCENE_EXTRA_FORMAT,
                                    KNOWN_VERSIONS)
            for key in REQUIRED:
                if key not in h5:
                    raise BopFormatError(f"{path}: no '{key}' dataset")
            for name, (dtype, _) in _ARRAYS.items():
                if name in h5:
                    arrays[name] = np.asarray(h5[name][()], dtype=dtype)
    except OSError as exc:
        raise BopFormatError(f"{path}: not a readable HDF5 file ({exc})") from None
    _check_shapes(path, arrays)
    meta = {}
    for key in _ATTRS:
        if key in attrs:
            value = attrs[key]
            value = value.decode() if isinstance(value, bytes) else value
            meta[key] = int(value) if key in ("seed", "scene_id") else str(value)
    return SceneExtra(**arrays, **meta, version=version)
