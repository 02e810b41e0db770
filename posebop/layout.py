"""Where each file of a BOP dataset lives."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from posebop.errors import BopFormatError

# The frame rate of a dataset's images when nothing records their times (a sidecar, scene_extra.h5): t = im_id / fps;
# the paper's datasets are 30 fps.
DEFAULT_FPS = 30.0

SCENE_FILES = ("scene_gt.json", "scene_camera.json", "scene_gt_info.json")
IMAGE_FOLDERS = ("rgb", "depth", "mask", "mask_visib")
MODELS_INFO = "models_info.json"


def scene_dir_name(scene_id: int) -> str:
    """The name of a scene's folder in a split: ``{scene_id:06d}``."""
    return f"{scene_id:06d}"


@dataclass(frozen=True)
class SceneLayout:
    """Paths of the files of one scene folder ``dir``: ``{split}/{scene_id:06d}`` of a dataset, or a folder
    a scene is written into before it is renamed into place."""

    dir: Path

    def file(self, name: str) -> Path:
        return Path(self.dir) / name

    @property
    def scene_gt(self) -> Path:
        return self.file("scene_gt.json")

    @property
    def scene_camera(self) -> Path:
        return self.file("scene_camera.json")

    @property
    def scene_gt_info(self) -> Path:
        return self.file("scene_gt_info.json")

    @property
    def scene_extra(self) -> Path:
        """The project's per-scene HDF5 with what the JSON files lack (posebop.formats.scene_extra)."""
        return self.file("scene_extra.h5")

    def rgb(self, im_id: int) -> Path:
        return Path(self.dir) / "rgb" / f"{im_id:06d}.png"

    def depth(self, im_id: int) -> Path:
        return Path(self.dir) / "depth" / f"{im_id:06d}.png"

    def mask(self, im_id: int, gt_id: int) -> Path:
        return Path(self.dir) / "mask" / f"{im_id:06d}_{gt_id:06d}.png"

    def mask_visib(self, im_id: int, gt_id: int) -> Path:
        return Path(self.dir) / "mask_visib" / f"{im_id:06d}_{gt_id:06d}.png"


@dataclass(frozen=True)
class DatasetLayout:
    """Paths of a BOP dataset ``root`` with one ``split`` folder (``test`` by default)."""

    root: Path
    split: str = "test"

    @property
    def split_dir(self) -> Path:
        return Path(self.root) / self.split

    @property
    def camera_json(self) -> Path:
        return Path(self.root) / "camera.json"

    @property
    def models_dir(self) -> Path:
        return Path(self.root) / "models"

    @property
    def models_info(self) -> Path:
        return self.models_dir / MODELS_INFO

    @property
    def targets_json(self) -> Path:
        return Path(self.root) / "test_targets_bop19.json"

    def scene_dir(self, scene_id: int) -> Path:
        return self.split_dir / scene_dir_name(scene_id)

    def scene(self, scene_id: int) -> SceneLayout:
        return SceneLayout(self.scene_dir(scene_id))

    def scene_ids(self) -> list[int]:
        """Scene ids with a finished scene folder (digits-only names; temporary folders are skipped)."""
        if not self.split_dir.is_dir():
            return []
        return sorted(int(p.name) for p in self.split_dir.iterdir() if p.is_dir() and p.name.isdigit())

    def select_scenes(self, scene_ids: Sequence[int] | None = None) -> list[int]:
        """``scene_ids`` (every scene when None) after checking that the dataset folder exists, that the split
        has scenes and that each requested scene exists; BopFormatError naming the folder otherwise."""
        if not Path(self.root).is_dir():
            raise BopFormatError(f"{self.root}: dataset folder is missing")
        available = self.scene_ids()
        if not available:
            raise BopFormatError(f"{self.split_dir}: no scene folders (000000, 000001, ...)")
        if scene_ids is None:
            return available
        unknown = [s for s in scene_ids if s not in available]
        if unknown:
            raise BopFormatError(f"{self.split_dir}: no scene {', '.join(map(str, unknown))} (scenes there: "
                                 f"{_id_list(available)})")
        return list(scene_ids)

    def missing_files(self, scene_ids: Sequence[int], scene_files: Sequence[str] = SCENE_FILES,
                      files: Sequence[Path] = ()) -> list[Path]:
        """Which of ``files`` and of each scene's ``scene_files`` do not exist."""
        missing = [Path(p) for p in files if not Path(p).is_file()]
        for sid in scene_ids:
            missing += [self.scene_file(sid, n) for n in scene_files if not self.scene_file(sid, n).is_file()]
        return missing

    def scene_file(self, scene_id: int, name: str) -> Path:
        return self.scene(scene_id).file(name)

    def rgb(self, scene_id: int, im_id: int) -> Path:
        return self.scene(scene_id).rgb(im_id)

    def depth(self, scene_id: int, im_id: int) -> Path:
        return self.scene(scene_id).depth(im_id)

    def mask(self, scene_id: int, im_id: int, gt_id: int) -> Path:
        return self.scene(scene_id).mask(im_id, gt_id)

    def mask_visib(self, scene_id: int, im_id: int, gt_id: int) -> Path:
        return self.scene(scene_id).mask_visib(im_id, gt_id)

    def scene_h5(self, scene_id: int) -> Path:
        """The project's per-scene HDF5 with what the JSON files lack (world poses, velocities, config)."""
        return self.scene(scene_id).scene_extra


def _id_list(ids: Sequence[int], limit: int = 10) -> str:
    return ", ".join(map(str, ids[:limit])) + (f", ... ({len(ids)} scenes)" if len(ids) > limit else "")


def missing_files_error(missing: Sequence[Path], purpose: str, limit: int = 5) -> BopFormatError:
    """One-line error naming the first missing file of a dataset, then the next ``limit`` and how many more."""
    also = ", ".join(str(p) for p in missing[1:limit + 1])
    more = f", ... and {len(missing) - limit - 1} more" if len(missing) > limit + 1 else ""
    return BopFormatError(f"{missing[0]}: file is missing (needed {purpose})" + (f"; also missing: {also}{more}"
                                                                                 if also else ""))
