"""Every object of a models folder in one scene, the camera at the origin, so that one object can be rendered
alone at a pose ``T_co`` (its world pose): the model scenes of the evaluator and of the estimator. Both render
through :meth:`poserender.renderer.OffscreenRenderer.render_alone`, the project's one object-alone render, which
the generator's masks use inside the dataset scenes; what differs between them is passed to it.

:class:`ModelScene` renders RGB and depth in the dataset scenes' own scene (``poserender.scene``, no table, a
plain background), the full image through its camera: the estimator's template views and its render-and-compare
step, which look like the dataset's images because they come out of the same renderer, with the dataset scenes'
near plane and depth readout.

:class:`ModelDepthRenderer` renders depth only, cropped, for VSD, from bare meshes (a BOP models folder need not
be textured), with its own near plane (1 cm by default) and the reversed depth map read back as float32
(``depth_readout="zero-far"``); the intrinsics come with each render, as each image of a dataset may have its
own. Each object is a mocap body with a mesh geom at the body origin (MuJoCo re-centres a mesh at its inertial
frame and puts the compensating offset in the geom pose, so the body pose is the model pose; a test checks
rendered depth against ray casting of the triangles). Renders are cropped: only a window of the image containing
the object's silhouette (the bounding box of its projected convex-hull vertices, plus a margin) is rasterised, by
giving MuJoCo's scene camera the sub-frustum of that window. Pixel centres stay exactly where they are in the
full image (u = fx X/Z + cx at integer u), so a crop equals the same pixels of a full render (tested); outside
the window the model has no surface.

MuJoCo is imported lazily, after :func:`poserender.backend.select_backend`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from posecore.geometry import convex_hull_points
from poserender.library import ObjectModel
from poserender.renderer import OffscreenRenderer
from poserender.renderer import Window as RenderWindow
from poserender.scene import ZFAR, BuiltScene, SceneSpec, offscreen_spec

Window = tuple[int, int, int, int]  # (u0, v0, width, height) in pixels of the full image
_PARKED = np.array([0.0, 0.0, -1000.0])  # where an object waits while another is rendered (behind the camera)


@dataclass(frozen=True)
class RenderMesh:
    """A triangle mesh in the model frame, metres."""

    vertices: np.ndarray
    faces: np.ndarray


class ModelDepthRenderer:
    """Renders the depth (metres, planar z, 0 where the model is absent) of one object at one pose.

    ``meshes``: obj_id -> RenderMesh (metres). ``width`` x ``height``: the full image size (the largest window).
    ``znear`` / ``zfar``: clip planes in metres.
    """

    def __init__(self, meshes: Mapping[int, RenderMesh], width: int, height: int, znear: float = 0.01,
                 zfar: float = ZFAR) -> None:
        from poserender.backend import mujoco
        from poserender.camera import mj_camera_pose, rotation_to_quat_wxyz

        self.width, self.height = int(width), int(height)
        spec = offscreen_spec("vsd_depth", self.width, self.height, znear, zfar)
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
        self._ids: dict[int, int] = {}
        self._hull: dict[int, np.ndarray] = {}
        for k, (obj_id, mesh) in enumerate(sorted(meshes.items())):
            v = np.asarray(mesh.vertices, dtype=np.float64)
            f = np.asarray(mesh.faces, dtype=np.int64)
            m = spec.add_mesh(name=f"obj_{obj_id}", uservert=v.reshape(-1).tolist(),
                              userface=f.reshape(-1).tolist())
            m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
            body = spec.worldbody.add_body(name=f"body_{obj_id}", mocap=True, mass=1.0,
                                           inertia=[1e-3, 1e-3, 1e-3])
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"obj_{obj_id}", contype=0, conaffinity=0)
            self._ids[obj_id] = k
            self._hull[obj_id] = convex_hull_points(v)
        pos, xmat = mj_camera_pose(np.eye(4))
        for name in ("main", "crop"):  # no intrinsics: each render brings its K
            cam = spec.worldbody.add_camera(name=name)
            cam.pos = pos
            cam.quat = rotation_to_quat_wxyz(xmat)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._kinematics = mujoco.mj_kinematics
        self.data.mocap_pos[:] = _PARKED
        self.data.mocap_quat[:] = np.array([1.0, 0.0, 0.0, 0.0])
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        self._renderer = OffscreenRenderer(self.model, self.width, self.height, depth_readout="zero-far")
        self.znear = float(self.model.vis.map.znear * self.model.stat.extent)
        self.zfar = float(self.model.vis.map.zfar * self.model.stat.extent)
        self._quat = rotation_to_quat_wxyz
        self._active: int | None = None

    @property
    def obj_ids(self) -> list[int]:
        return sorted(self._ids)

    def window(self, obj_id: int, T_co: np.ndarray, K: np.ndarray, margin: int = 2) -> Window | None:
        """The crop holding the silhouette of ``obj_id`` at ``T_co`` (None when it lies outside the image).

        When part of the model is not in front of the near plane, the whole image is used.
        """
        pts = self._hull[obj_id] @ T_co[:3, :3].T + T_co[:3, 3]
        if np.any(pts[:, 2] <= self.znear * 1.01):
            return (0, 0, self.width, self.height) if np.any(pts[:, 2] > 0) else None
        u = K[0, 0] * pts[:, 0] / pts[:, 2] + K[0, 2]
        v = K[1, 1] * pts[:, 1] / pts[:, 2] + K[1, 2]
        u0 = max(0, math.floor(u.min()) - margin)
        v0 = max(0, math.floor(v.min()) - margin)
        u1 = min(self.width, math.ceil(u.max()) + margin + 1)
        v1 = min(self.height, math.ceil(v.max()) + margin + 1)
        if u1 <= u0 or v1 <= v0:
            return None
        return (u0, v0, u1 - u0, v1 - v0)

    def render(self, obj_id: int, T_co: np.ndarray, K: np.ndarray, window: Window | None = None) -> np.ndarray:
        """Depth (metres, float64; 0 = no model surface) of ``obj_id`` at ``T_co`` seen with intrinsics ``K``,
        over ``window`` = (u0, v0, w, h) of the full image (default: the full image)."""
        u0, v0, w, h = window if window is not None else (0, 0, self.width, self.height)
        k = self._ids[obj_id]
        if self._active is not None and self._active != k:
            self.data.mocap_pos[self._active] = _PARKED
        self._active = k
        self.data.mocap_pos[k] = T_co[:3, 3]
        self.data.mocap_quat[k] = self._quat(T_co[:3, :3])
        self._kinematics(self.model, self.data)
        return self._renderer.render_alone(self.data, np.array([k]), RenderWindow(u0, v0, w, h), K=K)[1]

    def render_cropped(self, obj_id: int, T_co: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, Window] | None:
        """``(depth crop, window)`` covering the object's silhouette, or None when it is outside the image."""
        win = self.window(obj_id, T_co, K)
        if win is None:
            return None
        return self.render(obj_id, T_co, K, win), win

    def render_full(self, obj_id: int, T_co: np.ndarray, K: np.ndarray) -> np.ndarray:
        """Full-image depth (metres, 0 = absent) of one object, rendered through its crop."""
        out = np.zeros((self.height, self.width))
        res = self.render_cropped(obj_id, T_co, K)
        if res is not None:
            d, (u0, v0, w, h) = res
            out[v0:v0 + h, u0:u0 + w] = d
        return out

    def render_scene(self, objects: list[tuple[int, np.ndarray]], K: np.ndarray) -> np.ndarray:
        """Depth of several objects together (per-pixel nearest surface; each object rendered alone, so only
        for building test scenes, where objects do not interpenetrate)."""
        out = np.zeros((self.height, self.width))
        for obj_id, T in objects:
            d = self.render_full(obj_id, T, K)
            m = (d > 0) & ((out == 0) | (d < out))
            out[m] = d[m]
        return out

    def close(self) -> None:
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None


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
        self.K = np.asarray(K, float)

    def render(self, obj_id: int, T_co: np.ndarray, window: Window | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``window`` = (u0, v0, w, h): only that part of the image (a software rasteriser's cost is the pixels
        drawn; the window of the full render, the same pixels)."""
        poses = [_AWAY] * len(self.ids)
        poses[self._slot[obj_id]] = np.asarray(T_co, float)
        self.scene.set_poses(np.eye(4), poses)
        win = None if window is None else RenderWindow(*(int(x) for x in window))
        rgb, depth = self.renderer.render_alone(self.scene.data, self.scene.object_geoms[self._slot[obj_id]],
                                                win, K=None if win is None else self.K, rgb=True)
        depth[depth > _SKY_M] = 0.0  # the skybox writes depth (~13 m) where nothing else is drawn
        return rgb, depth

    def close(self) -> None:
        self.renderer.close()
