"""One MuJoCo scene holding every model of a models folder (no table, a plain background), so that any one object
can be rendered alone at any pose through a given pinhole camera: template views when the template set is built,
and the render-and-compare step of the refinement. The scene and lights are synth's (``synth.scene``), rendered by
``poserender``: templates look like the dataset's images because they come out of the same renderer."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from poserender.renderer import OffscreenRenderer
from synth.objects.library import ObjectModel
from synth.scene import BuiltScene, SceneSpec

_SKY_M = 8.0
_AWAY = np.eye(4)
_AWAY[:3, 3] = [0.0, 0.0, -50.0]  # where the objects not rendered wait (behind the camera)


class ModelScene:
    """Render object ``obj_id`` alone at ``T_co`` (camera at the origin): RGB (H, W, 3) uint8 and depth (H, W) m."""

    def __init__(self, models: Mapping[int, ObjectModel], K: np.ndarray, width: int, height: int,
                 background: tuple[float, float, float] = (0.45, 0.45, 0.45)) -> None:
        self.ids = sorted(models)
        self._slot = {oid: i for i, oid in enumerate(self.ids)}
        # a uniform skybox: a plain background, neither black (SIFT finds corners on a black/object border the
        # same way) nor the table (which would teach the templates the table's texture)
        spec = SceneSpec(objects=[models[i] for i in self.ids], K=np.asarray(K, float), width=int(width),
                         height=int(height), table=False, background=(background, background))
        self.scene = BuiltScene(spec)
        self.renderer = OffscreenRenderer(self.scene.model, int(width), int(height))
        self.width, self.height = int(width), int(height)

    def render(self, obj_id: int, T_co: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        poses = [_AWAY] * len(self.ids)
        poses[self._slot[obj_id]] = np.asarray(T_co, float)
        self.scene.set_poses(np.eye(4), poses)
        rgb, depth = self.renderer.render_rgbd(self.scene.data)
        depth[depth > _SKY_M] = 0.0  # the skybox writes depth (~13 m) where nothing else is drawn
        return rgb, depth

    def close(self) -> None:
        self.renderer.close()
