"""``tracker view``: a dataset scene in rerun (poseview.recording) with the per-frame estimates (red meshes, labels
with scores), the tracker output (green meshes) and the tracker's states from its HDF5 (1-sigma position
ellipsoids from the stored covariance, green when valid, grey when not, labelled with the track id)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posebop.layout import DEFAULT_FPS, DatasetLayout
from posebop.results import Estimate
from posebop.scene import foreign_camera_path
from poseview.recording import (
    ESTIMATE_COLOR,
    TRACKED_COLOR,
    WORLD,
    SceneView,
    check_scene,
    check_view_output,
    log_dataset_scene,
    open_scene_view,
    quaternions_xyzw,
    read_scene_estimates,
    recording,
)

TRACKS = f"{WORLD}/tracks"
INVALID_COLOR = (150, 150, 150)


def position_ellipsoid(T_wo: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1-sigma half sizes (3,) and world rotation (3, 3) of the position part of a pose covariance (6, 6) in
    GTSAM's ``[omega; v]`` object-frame order: the translation perturbation is ``R_wo v``, so its world
    covariance is ``R_wo C_vv R_wo^T``."""
    R = T_wo[:3, :3]
    C = R @ cov[3:, 3:] @ R.T
    eigval, eigvec = np.linalg.eigh(0.5 * (C + C.T))
    if np.linalg.det(eigvec) < 0:
        eigvec[:, 0] = -eigvec[:, 0]
    return np.sqrt(np.clip(eigval, 0.0, None)), eigvec


def _by_image(estimates: Sequence[Estimate]) -> dict[int, list[Estimate]]:
    out: dict[int, list[Estimate]] = {}
    for e in estimates:
        out.setdefault(e.im_id, []).append(e)
    return out


def _read_checked(path: Path, view: SceneView) -> list[Estimate]:
    return read_scene_estimates(path, view)


def _log_estimates(view: SceneView, layer: str, by_image: dict[int, list[Estimate]], objects: list[int],
                   color: tuple[int, int, int], im_id: int) -> None:
    poses: dict[int, list[np.ndarray]] = {}
    labels: dict[int, list[str]] = {}
    T_wc = view.T_wc[im_id]
    for e in by_image.get(im_id, []):
        poses.setdefault(e.obj_id, []).append(T_wc @ e.T_co)
        labels.setdefault(e.obj_id, []).append(f"{e.obj_id} {e.score:.2f}")
    view.log_poses(layer, poses, objects, color, labels)


def check_track_file(h5: Path, view: SceneView) -> None:
    """BopFormatError unless ``h5`` holds tracker states of the viewed scene (see :func:`_track_states`)."""
    _track_states(h5, view)


def _track_states(h5: Path, view: SceneView) -> dict[int, list[tuple[int, int, np.ndarray, np.ndarray, bool]]]:
    """im_id -> [(track id, obj id, T_wo, cov, valid)] of the viewed scene in a tracks HDF5; BopFormatError when
    the file's scene is not this one (a run on another dataset: other images, another camera path, objects the
    dataset has no model of)."""
    from posebop.formats.tracks import read_tracks

    scene_id = view.scene_id
    tracks = read_tracks(h5)
    if scene_id not in tracks.scenes:
        raise BopFormatError(f"{h5}: no scene {scene_id} (scenes there: "
                             f"{', '.join(map(str, sorted(tracks.scenes))) or 'none'})")
    scene = tracks.scenes[scene_id]
    why = foreign_camera_path(view.cams, scene.camera_im_id, scene.camera_T_wc)
    unknown = sorted({rec.obj_id for rec in scene.tracks.values()} - view.models_info_ids)
    if why is None and unknown:
        why = f"object {unknown[0]} is not in models_info.json"
    if why is not None:
        raise BopFormatError(f"{h5}: scene {scene_id}: {why}: tracker states of a run on another dataset?")
    out: dict[int, list] = {}
    for tid, rec in scene.tracks.items():
        for k, im_id in enumerate(rec.im_id):
            out.setdefault(int(im_id), []).append((tid, rec.obj_id, rec.T_wo[k], rec.cov[k], bool(rec.valid[k])))
    return out


def _log_tracks(view: SceneView, states: dict[int, list], im_id: int) -> None:
    import rerun as rr

    rows = states.get(im_id, [])
    centers, halves, quats, colors, labels = [], [], [], [], []
    for tid, obj_id, T_wo, cov, valid in rows:
        half, R = position_ellipsoid(T_wo, cov)
        centers.append(T_wo[:3, 3])
        halves.append(half)
        quats.append(quaternions_xyzw(R)[0])
        colors.append(TRACKED_COLOR if valid else INVALID_COLOR)
        labels.append(f"track {tid} ({obj_id}){'' if valid else ' not valid'}")
    view.rec.log(TRACKS, rr.Ellipsoids3D(centers=np.reshape(centers, (-1, 3)), half_sizes=np.reshape(halves, (-1, 3)),
                                         quaternions=[rr.Quaternion(xyzw=q) for q in quats], colors=colors,
                                         labels=labels, fill_mode="majorwireframe"))


def write_tracker_view(dataset: Path, scene_id: int, out: Path | None, estimates: Path | None = None,
                       tracked: Path | None = None, h5: Path | None = None, split: str = "test",
                       downscale: int = 1, spawn: bool = False, fps: float = DEFAULT_FPS,
                       progress: Callable[[int, int], None] | None = None) -> int:
    """Log one scene with the estimates (``estimates`` CSV), the tracker output (``tracked`` CSV) and its states
    (``h5``; default: the HDF5 next to ``tracked`` when there is one) to ``out`` (.rrd) and/or a spawned
    viewer. Every input is checked before the file is started. Returns the frames logged."""
    check_view_output(out, spawn)
    check_scene(DatasetLayout(Path(dataset), split), scene_id)
    if h5 is None and tracked is not None and Path(tracked).with_suffix(".h5").is_file():
        h5 = Path(tracked).with_suffix(".h5")
    # read and check every input before the recording starts: no partial file for a bad input
    view = open_scene_view(None, dataset, scene_id, split, fps)
    per_frame = _by_image(_read_checked(Path(estimates), view)) if estimates else {}
    tracked_by = _by_image(_read_checked(Path(tracked), view)) if tracked else {}
    states = _track_states(Path(h5), view) if h5 else {}
    est_objects = sorted({e.obj_id for es in per_frame.values() for e in es})
    tracked_objects = sorted({e.obj_id for es in tracked_by.values() for e in es})

    def log_frame(im_id: int) -> None:
        if per_frame:
            _log_estimates(view, "estimates", per_frame, est_objects, ESTIMATE_COLOR, im_id)
        if tracked_by:
            _log_estimates(view, "tracked", tracked_by, tracked_objects, TRACKED_COLOR, im_id)
        if h5:
            _log_tracks(view, states, im_id)

    with recording("tracker_view", out, spawn) as rec:
        view.rec = rec
        return log_dataset_scene(view, downscale, per_frame=log_frame, progress=progress)
