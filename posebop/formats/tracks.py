"""The tracker's output ``.h5`` (``tracker run`` writes it next to its results CSV): every track state per frame,
enough to re-apply any output thresholds without tracking again (docs/formats.md).

Per scene group ``scene_{scene_id:06d}``: the camera pose of each processed image (``camera/im_id``,
``camera/T_wc``) and a group ``track_{track_id:06d}`` per track with its per-frame states. Metres, radians,
seconds; ``T_wo`` is the object pose in the world, ``cov`` its 6x6 covariance in GTSAM's ``[omega; v]`` order in
the object frame (a right perturbation ``T_wo Exp(xi)``).
"""

from __future__ import annotations

import ast
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from posebop.errors import BopFormatError
from posebop.formats import check_version

TRACKS_FORMAT = "pose-tracks"
TRACKS_VERSION = 1
KNOWN_VERSIONS = (1,)
UNITS = "metres, radians, seconds; cov in GTSAM [omega; v] order, object frame"
_STATE_ARRAYS = ("im_id", "t", "T_wo", "cov", "valid", "confident", "measured", "score")  # file order


@dataclass(frozen=True)
class TrackRecord:
    """One track's states, one per image the tracker output it for (k of them): ``im_id`` (k,), ``t`` (k,) s,
    ``T_wo`` (k, 4, 4) m, ``cov`` (k, 6, 6) ``[omega; v]`` object frame, ``valid`` (k,) the tracker output it,
    ``confident`` (k,) under the output thresholds, ``measured`` (k,) a measurement arrived at that frame,
    ``score`` (k,) in [0, 1]."""

    track_id: int
    obj_id: int
    im_id: np.ndarray
    t: np.ndarray
    T_wo: np.ndarray
    cov: np.ndarray
    valid: np.ndarray
    confident: np.ndarray
    measured: np.ndarray
    score: np.ndarray


@dataclass(frozen=True)
class SceneTracks:
    """One scene: the camera pose ``camera_T_wc`` (n, 4, 4) of each processed image ``camera_im_id`` (n,), the
    tracks by id (in id order) and the tracker's counters ``stats``."""

    scene_id: int
    camera_im_id: np.ndarray
    camera_T_wc: np.ndarray
    tracks: Mapping[int, TrackRecord] = field(default_factory=dict)
    stats: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class TracksFile:
    """A whole file: ``scenes`` by id, ``config`` the tracker configuration as written (a Python literal of
    its ``to_dict()``; :func:`literal_or_text` parses it), the format ``version``."""

    scenes: Mapping[int, SceneTracks]
    config: str = ""
    version: int = TRACKS_VERSION


def scene_group(scene_id: int) -> str:
    return f"scene_{scene_id:06d}"


def track_group(track_id: int) -> str:
    return f"track_{track_id:06d}"


class TracksWriter:
    """Writes a tracks file scene by scene (``with TracksWriter(path, config) as w: w.write_scene(...)``), into
    ``{path}.tmp`` renamed to ``path`` when the block ends without an exception: no half-written file under the
    final name. ``config``: the tracker configuration's ``to_dict()`` (or the text a read file held)."""

    def __init__(self, path: Path, config: Mapping[str, Any] | str):
        self.path = Path(path)
        self.tmp = self.path.with_name(self.path.name + ".tmp")
        self.config = config if isinstance(config, str) else repr(dict(config))
        self._h5 = None

    def __enter__(self) -> TracksWriter:
        import h5py

        self._h5 = h5py.File(self.tmp, "w")
        self._h5.attrs["format"] = TRACKS_FORMAT
        self._h5.attrs["version"] = TRACKS_VERSION
        self._h5.attrs["config"] = self.config
        self._h5.attrs["units"] = UNITS
        return self

    def write_scene(self, scene: SceneTracks) -> None:
        g = self._h5.create_group(scene_group(scene.scene_id))
        g.create_dataset("camera/im_id", data=np.asarray(scene.camera_im_id, dtype=np.int64))
        g.create_dataset("camera/T_wc", data=np.asarray(scene.camera_T_wc, dtype=np.float64).reshape(-1, 4, 4))
        for tid, tr in scene.tracks.items():
            tg = g.create_group(track_group(tid))
            tg.attrs["obj_id"] = int(tr.obj_id)
            tg.attrs["track_id"] = int(tid)
            for name in _STATE_ARRAYS:
                dtype = {"im_id": np.int64, "valid": bool, "confident": bool, "measured": bool}.get(name)
                tg.create_dataset(name, data=np.asarray(getattr(tr, name), dtype=dtype))
        g.attrs["stats"] = repr(dict(scene.stats))

    def __exit__(self, exc_type, exc, tb) -> None:
        self._h5.close()
        if exc_type is None:
            os.replace(self.tmp, self.path)
        else:
            self.tmp.unlink(missing_ok=True)


def write_tracks(path: Path, tracks: TracksFile) -> None:
    """Write a whole :class:`TracksFile` at once (what :func:`read_tracks` returns gives the same file back)."""
    with TracksWriter(path, tracks.config) as w:
        for scene in tracks.scenes.values():
            w.write_scene(scene)


def literal_or_text(text: str) -> Any:
    """A Python literal attribute (``config``, ``stats``) parsed, or the text itself when it is not a literal
    (a config holding ``inf``, say)."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _scene(path: Path, name: str, g) -> SceneTracks:
    where = f"{path}: {name}"
    try:
        sid = int(name.split("_", 1)[1])
        cam_im = np.asarray(g["camera/im_id"][()], dtype=np.int64)
        cam_T = np.asarray(g["camera/T_wc"][()], dtype=np.float64)
    except (KeyError, ValueError, IndexError) as exc:
        raise BopFormatError(f"{where}: needs camera/im_id and camera/T_wc ({exc})") from None
    if cam_T.shape != (len(cam_im), 4, 4):
        raise BopFormatError(f"{where}: camera/T_wc has shape {cam_T.shape}, expected ({len(cam_im)}, 4, 4)")
    tracks = {}
    for tname in sorted(n for n in g if n.startswith("track_")):  # track-id order, as the tracker's predict
        tg = g[tname]
        try:
            arrays = {n: np.asarray(tg[n][()]) for n in _STATE_ARRAYS}
            obj_id, tid = int(tg.attrs["obj_id"]), int(tg.attrs.get("track_id", int(tname.split("_", 1)[1])))
        except (KeyError, ValueError) as exc:
            raise BopFormatError(f"{where}/{tname}: needs obj_id and {', '.join(_STATE_ARRAYS)} ({exc})") from None
        k = len(arrays["im_id"])
        for n, shape in (("t", (k,)), ("T_wo", (k, 4, 4)), ("cov", (k, 6, 6)), ("valid", (k,)),
                         ("confident", (k,)), ("measured", (k,)), ("score", (k,))):
            if arrays[n].shape != shape:
                raise BopFormatError(f"{where}/{tname}: '{n}' has shape {arrays[n].shape}, expected {shape}")
        tracks[tid] = TrackRecord(
            tid, obj_id, arrays["im_id"].astype(np.int64), arrays["t"].astype(np.float64),
            arrays["T_wo"].astype(np.float64), arrays["cov"].astype(np.float64), arrays["valid"].astype(bool),
            arrays["confident"].astype(bool), arrays["measured"].astype(bool), arrays["score"].astype(np.float64))
    stats = literal_or_text(_text(g.attrs["stats"])) if "stats" in g.attrs else {}
    return SceneTracks(sid, cam_im, cam_T, tracks, stats if isinstance(stats, dict) else {})


class _Reader:
    """An open tracks file whose format and version were checked."""

    def __init__(self, path: Path):
        import h5py

        self.path = Path(path)
        try:
            self.h5 = h5py.File(self.path, "r")
        except OSError as exc:
            raise BopFormatError(f"{self.path}: not a readable HDF5 file ({exc})") from None
        try:
            self.version = check_version(self.path, self.h5.attrs.get("format"), self.h5.attrs.get("version"),
                                         TRACKS_FORMAT, KNOWN_VERSIONS)
        except BopFormatError:
            self.h5.close()
            raise

    def scenes(self, scene_ids: Sequence[int] | None) -> Iterator[SceneTracks]:
        for name, g in self.h5.items():
            if name.startswith("scene_"):
                scene = _scene(self.path, name, g)
                if scene_ids is None or scene.scene_id in scene_ids:
                    yield scene


def iter_scenes(path: Path, scene_ids: Sequence[int] | None = None) -> Iterator[SceneTracks]:
    """The scenes of a tracks file one at a time, in file order (``scene_ids``: only those). A file without
    ``format`` / ``version`` attributes (written before they existed) is version 1. BopFormatError naming the
    file and group for another format, an unknown version or a malformed group."""
    reader = _Reader(path)
    with reader.h5:
        yield from reader.scenes(scene_ids)


def read_tracks(path: Path, scene_ids: Sequence[int] | None = None) -> TracksFile:
    """A whole tracks file (``scene_ids``: only those scenes); errors as :func:`iter_scenes`."""
    reader = _Reader(path)
    with reader.h5:
        scenes = {s.scene_id: s for s in reader.scenes(scene_ids)}
        return TracksFile(scenes, _text(reader.h5.attrs.get("config", "")), reader.version)
