"""One off-screen GL context per process rendering RGB + depth of a MuJoCo model, and object-alone depth in an
arbitrary window of the image plane (exact crops: the same rasterisation as the full image, shifted by an
integer number of pixels), which is how masks and ``px_count_all`` are computed without full-size renders."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from posecore.geometry import pinhole_matrix
from poserender.backend import mujoco

GROUP_TARGET = 0  # objects that are ground-truth targets
GROUP_HIDDEN = 5  # where geoms go while another object is rendered alone
GROUP_SCENERY = 2  # table, occluders: drawn in the image, never in object-alone renders


@dataclass(frozen=True)
class Window:
    """A pixel window of the (unbounded) image plane: columns u0..u0+w-1, rows v0..v0+h-1."""

    u0: int
    v0: int
    w: int
    h: int


class OffscreenRenderer:
    """The model must be compiled with ``visual.quality.offsamples = 0``: with multisampling the depth read back
    is a resolved sample that sits a fraction of a pixel off the pixel centre (measured: ~0.1 px, ~1 mm).

    Renders ``model`` through two cameras of it: ``main_cam`` (the dataset camera, full image) and
    ``crop_cam`` (same pose, intrinsics rewritten per call to render a window).

    Both cameras must be OpenCV-convention cameras configured with :func:`poserender.camera.configure_camera` and
    attached at the same pose. Depth is planar z in metres, 0 where nothing was hit.
    """

    # object-alone depth rendered with flat colours (MuJoCo's segmentation mode): the same depth, faster
    flat_alone_depth: bool = True

    def __init__(self, model: mujoco.MjModel, width: int, height: int, main_cam: str = "main",
                 crop_cam: str = "crop", shadows: bool = False) -> None:
        self.model = model
        self.width, self.height = int(width), int(height)
        self.buf_w = int(model.vis.global_.offwidth)
        self.buf_h = int(model.vis.global_.offheight)
        if self.buf_w < self.width or self.buf_h < self.height:
            raise ValueError("model's offscreen buffer is smaller than the image")
        self.main_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, main_cam)
        self.crop_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, crop_cam)
        if model.vis.quality.offsamples != 0:
            raise ValueError("compile the model with visual.quality.offsamples = 0 (exact depth, see class doc)")
        if self.main_id < 0 or self.crop_id < 0:
            raise ValueError(f"model needs cameras '{main_cam}' and '{crop_cam}'")
        self._gl = mujoco.GLContext(self.buf_w, self.buf_h)
        self._gl.make_current()
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scn = mujoco.MjvScene(model, maxgeom=max(100, 4 * model.ngeom))
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._geom_group = model.geom_group.copy()
        ext = model.stat.extent
        self._near = model.vis.map.znear * ext
        self._far = model.vis.map.zfar * ext
        self._main_intrinsic = model.cam_intrinsic[self.main_id].copy()
        self._main_sensor = model.cam_sensorsize[self.main_id].copy()
        # focal / principal lengths per pixel, as the compiler derived them from the sensor size
        self._fx = self._main_intrinsic[0] * self.width / self._main_sensor[0]
        self._fy = self._main_intrinsic[1] * self.height / self._main_sensor[1]
        self._cx = self.width / 2.0 - 0.5 - self._main_intrinsic[2] * self.width / self._main_sensor[0]
        self._cy = self.height / 2.0 - 0.5 - self._main_intrinsic[3] * self.height / self._main_sensor[1]

    @property
    def K(self) -> np.ndarray:
        """The main camera's pinhole matrix as compiled into the model."""
        return pinhole_matrix(self._fx, self._fy, self._cx, self._cy)

    def close(self) -> None:
        self._con.free()
        self._gl.free()

    def _draw(self, data: mujoco.MjData, camid: int, w: int, h: int, rgb: bool) -> tuple[np.ndarray | None,
                                                                                          np.ndarray]:
        self._gl.make_current()
        self._cam.fixedcamid = camid
        mujoco.mjv_updateScene(self.model, data, self._opt, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL,
                               self._scn)
        rect = mujoco.MjrRect(0, 0, w, h)
        mujoco.mjr_render(rect, self._scn, self._con)
        color = np.empty((h, w, 3), np.uint8) if rgb else None
        zbuf = np.empty((h, w), np.float32)
        mujoco.mjr_readPixels(color, zbuf, rect, self._con)
        near, far = self._near, self._far
        depth = near / (1.0 - zbuf.astype(np.float64) * (1.0 - near / far))
        depth[zbuf >= 1.0] = 0.0
        depth = np.flipud(depth)
        return (np.flipud(color) if rgb else None), depth

    def render_rgbd(self, data: mujoco.MjData, visible_groups: tuple[int, ...] = (GROUP_TARGET, GROUP_SCENERY)
                    ) -> tuple[np.ndarray, np.ndarray]:
        """RGB (H, W, 3 uint8) and depth (H, W float64, metres) of the whole scene from the main camera."""
        self._set_groups(visible_groups)
        rgb, depth = self._draw(data, self.main_id, self.width, self.height, rgb=True)
        return rgb, depth

    def render_rgb(self, data: mujoco.MjData) -> np.ndarray:
        """RGB only (for motion-blur sub-frames and benchmarks)."""
        self._set_groups((GROUP_TARGET, GROUP_SCENERY))
        return self._draw(data, self.main_id, self.width, self.height, rgb=True)[0]

    def _set_groups(self, groups: tuple[int, ...]) -> None:
        for g in range(6):
            self._opt.geomgroup[g] = 1 if g in groups else 0

    def render_alone_depth(self, data: mujoco.MjData, geom_ids: np.ndarray, window: Window) -> np.ndarray:
        """Depth of the given geoms alone (everything else hidden) in ``window`` of the image plane.

        The window may extend past the image (for ``px_count_all``); it is tiled when larger than the buffer.
        """
        groups = self.model.geom_group
        groups[:] = np.where(self._geom_group == GROUP_TARGET, GROUP_HIDDEN, self._geom_group)
        groups[geom_ids] = GROUP_TARGET
        self._set_groups((GROUP_TARGET,))
        # a skybox writes depth (~13 m) wherever nothing else is drawn: it would join the object's silhouette
        flags = self._scn.flags
        skybox, segment = flags[mujoco.mjtRndFlag.mjRND_SKYBOX], flags[mujoco.mjtRndFlag.mjRND_SEGMENT]
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
        # only depth is read: flat colours without lighting or textures rasterise the same triangles (the same
        # depth, tested) at about half the cost in a software rasteriser
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = int(self.flat_alone_depth)
        out = np.zeros((window.h, window.w))
        try:
            for v in range(0, window.h, self.buf_h):
                for u in range(0, window.w, self.buf_w):
                    tw, th = min(self.buf_w, window.w - u), min(self.buf_h, window.h - v)
                    self._set_crop(window.u0 + u, window.v0 + v, tw, th)
                    out[v:v + th, u:u + tw] = self._draw(data, self.crop_id, tw, th, rgb=False)[1]
        finally:
            groups[:] = self._geom_group
            flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = skybox
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segment
        return out

    def _set_crop(self, u0: int, v0: int, w: int, h: int) -> None:
        m, c = self.model, self.crop_id
        cx, cy = self._cx - u0, self._cy - v0
        m.cam_sensorsize[c] = [w / 1000.0, h / 1000.0]
        m.cam_resolution[c] = [w, h]
        m.cam_intrinsic[c] = [self._fx / 1000.0, self._fy / 1000.0, (w / 2.0 - 0.5 - cx) / 1000.0,
                              (h / 2.0 - 0.5 - cy) / 1000.0]
