"""Where each file of a BOP dataset lives."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

SCENE_FILES = ("scene_gt.json", "scene_camera.json", "scene_gt_info.json")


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
    def targets_json(self) -> Path:
        return Path(self.root) / "test_targets_bop19.json"

    def scene_dir(self, scene_id: int) -> Path:
        return self.split_dir / f"{scene_id:06d}"

    def scene_ids(self) -> list[int]:
        """Scene ids with a finished scene folder (digits-only names; temporary folders are skipped)."""
        if not self.split_dir.is_dir():
            return []
        return sorted(int(p.name) for p in self.split_dir.iterdir() if p.is_dir() and p.name.isdigit())

    def scene_file(self, scene_id: int, name: str) -> Path:
        return self.scene_dir(scene_id) / name

    def rgb(self, scene_id: int, im_id: int) -> Path:
        return self.scene_dir(scene_id) / "rgb" / f"{im_id:06d}.png"

    def depth(self, scene_id: int, im_id: int) -> Path:
        return self.scene_dir(scene_id) / "depth" / f"{im_id:06d}.png"

    def mask(self, scene_id: int, im_id: int, gt_id: int) -> Path:
        return self.scene_dir(scene_id) / "mask" / f"{im_id:06d}_{gt_id:06d}.png"

    def mask_visib(self, scene_id: int, im_id: int, gt_id: int) -> Path:
        return self.scene_dir(scene_id) / "mask_visib" / f"{im_id:06d}_{gt_id:06d}.png"

    def scene_h5(self, scene_id: int) -> Path:
        """The project's per-scene HDF5 with what the JSON files lack (world poses, velocities, config)."""
        return self.scene_dir(scene_id) / "scene_extra.h5"
