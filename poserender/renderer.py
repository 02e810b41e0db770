"""One off-screen GL context per process rendering RGB + depth of a MuJoCo model, and the project's one
object-alone render (:meth:`OffscreenRenderer.render_alone`): some geoms alone, in an arbitrary window of the
image plane (exact crops: the same rasterisation as the full image, shifted by an integer number of pixels).
The generator's masks and ``px_count_all``, the evaluator's VSD depth and the estimator's templates all come
out of it (``poserender.alone`` holds the model scenes of the latter two)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from posecore.geometry import pinhole_matrix
from poserender.backend import mujoco

GROUP_TARGET = 0  # objects that are ground-truth targets
GROUP_HIDDEN = 5  # where geoms go while another object is rendered alone
GROUP_SCENERY = 2  # table, occluders: drawn in the image, never in object-alone renders

# How depth is read back. "zero-near": the GL depth buffer (0 at the near plane) converted in float64, as the
# dataset scenes store it. "zero-far": MuJoCo's reversed depth map (0 at the far plane), converted with float32
# clip constants and rounded to float32, as the evaluator's VSD renders have always been (its crops are cached
# as float32 exactly because of this).
DEPTH_READOUTS = ("zero-near", "zero-far")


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

    Both cameras must be OpenCV-convention cameras attached at the same pose. The crop camera is only used for
    windows rendered with the model's own intrinsics, which need both configured with
    :func:`poserender.camera.configure_camera`; a scene whose intrinsics come with each render (``K`` of
    :meth:`render_alone`) may leave them unset. Depth is planar z in metres, 0 where nothing was hit, read back
    as ``depth_readout`` says (:data:`DEPTH_READOUTS`).
    """

    # object-alone depth rendered with flat colours (MuJoCo's segmentation mode): the same depth, faster
    flat_alone_depth: bool = True

    def __init__(self, model: mujoco.MjModel, width: int, height: int, main_cam: str = "main",
                 crop_cam: str = "crop", shadows: bool = False, depth_readout: str = "zero-near") -> None:
        if depth_readout not in DEPTH_READOUTS:
            raise ValueError(f"depth_readout must be one of {DEPTH_READOUTS}, not {depth_readout!r}")
        self.model = model
        self.depth_readout = depth_readout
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
        if depth_readout == "zero-far":
            self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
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
        # the reversed map's clip constants, in float32: depth = d / (z + c)
        zf, zn = np.float32(self._far), np.float32(self._near)
        self._zf_c = np.float32(-0.5) * (-(zf + zn) / (zf - zn)) - np.float32(0.5)
        self._zf_d = np.float32(-0.5) * (-(np.float32(2) * zf * zn) / (zf - zn))
        self._main_intrinsic = model.cam_intrinsic[self.main_id].copy()
        self._main_sensor = model.cam_sensorsize[self.main_id].copy()
        self._has_intrinsics = bool(np.all(self._main_sensor > 0))
        if self._has_intrinsics:  # focal / principal lengths per pixel, as the compiler derived them
            self._fx = self._main_intrinsic[0] * self.width / self._main_sensor[0]
            self._fy = self._main_intrinsic[1] * self.height / self._main_sensor[1]
            self._cx = self.width / 2.0 - 0.5 - self._main_intrinsic[2] * self.width / self._main_sensor[0]
            self._cy = self.height / 2.0 - 0.5 - self._main_intrinsic[3] * self.height / self._main_sensor[1]

    @property
    def K(self) -> np.ndarray:
        """The main camera's pinhole matrix as compiled into the model."""
        if not self._has_intrinsics:
            raise ValueError("the model's main camera has no intrinsics (its renders take K per call)")
        return pinhole_matrix(self._fx, self._fy, self._cx, self._cy)

    def close(self) -> None:
        self._con.free()
        self._gl.free()

    def _draw(self, data: mujoco.MjData, camid: int, w: int, h: int, rgb: bool,
              frustum: tuple[int, int, np.ndarray] | None = None) -> tuple[np.ndarray | None, np.ndarray]:
        """One render of ``w`` x ``h`` pixels through camera ``camid``; ``frustum = (u0, v0, K)`` replaces its
        frustum by the window at (u0, v0) of an image seen with intrinsics ``K``."""
        self._gl.make_current()
        self._cam.fixedcamid = camid
        mujoco.mjv_updateScene(self.model, data, self._opt, self._pert, self._cam, mujoco.mjtCatBit.mjCAT_ALL,
                               self._scn)
        if frustum is not None:
            _set_frustum(self._scn, *frustum, w, h)
        rect = mujoco.MjrRect(0, 0, w, h)
        mujoco.mjr_render(rect, self._scn, self._con)
        color = np.empty((h, w, 3), np.uint8) if rgb else None
        zbuf = np.empty((h, w), np.float32)
        mujoco.mjr_readPixels(color, zbuf, rect, self._con)
        if self.depth_readout == "zero-far":
            depth = (self._zf_d / (np.flipud(zbuf).astype(np.float64) + self._zf_c)).astype(np.float32)
            depth = depth.astype(np.float64)
            depth[depth >= self._far * 0.999] = 0.0
        else:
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

    def render_alone(self, data: mujoco.MjData, geom_ids: np.ndarray, window: Window | None = None, *,
                     K: np.ndarray | None = None, rgb: bool = False) -> tuple[np.ndarray | None, np.ndarray]:
        """The given geoms alone (every other target geom and the scenery hidden): ``(rgb or None, depth)``.

        ``window`` (default: the full image through the main camera) may extend past the image (for
        ``px_count_all``); it is tiled when larger than the buffer. Its pixels are those of the model's own
        camera, or, with ``K``, those of an image seen with intrinsics ``K`` from the main camera's pose (the
        scene camera's frustum is set per render, so one model serves any intrinsics). Depth only (``rgb``
        false) renders flat colours without the skybox; with ``rgb`` the object is shaded over the scene's
        background as in a full render.
        """
        if window is None:
            window = Window(0, 0, self.width, self.height)
            if K is None:  # the main camera itself: the same projection as render_rgbd
                return self._alone(data, geom_ids, rgb, lambda: self._draw(data, self.main_id, self.width,
                                                                            self.height, rgb))
        return self._alone(data, geom_ids, rgb, lambda: self._tiles(data, window, K, rgb))

    def _alone(self, data: mujoco.MjData, geom_ids: np.ndarray, rgb: bool, draw):
        groups = self.model.geom_group
        groups[:] = np.where(self._geom_group == GROUP_TARGET, GROUP_HIDDEN, self._geom_group)
        groups[geom_ids] = GROUP_TARGET
        self._set_groups((GROUP_TARGET,))
        flags = self._scn.flags
        skybox, segment = flags[mujoco.mjtRndFlag.mjRND_SKYBOX], flags[mujoco.mjtRndFlag.mjRND_SEGMENT]
        if not rgb:
            # a skybox writes depth (~13 m) wherever nothing else is drawn: it would join the silhouette
            flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
            # flat colours without lighting or textures rasterise the same triangles (the same depth, tested)
            # at about half the cost in a software rasteriser
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = int(self.flat_alone_depth)
        try:
            return draw()
        finally:
            groups[:] = self._geom_group
            flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = skybox
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segment

    def _tiles(self, data: mujoco.MjData, window: Window, K: np.ndarray | None, rgb: bool
               ) -> tuple[np.ndarray | None, np.ndarray]:
        color = np.zeros((window.h, window.w, 3), np.uint8) if rgb else None
        out = np.zeros((window.h, window.w))
        for v in range(0, window.h, self.buf_h):
            for u in range(0, window.w, self.buf_w):
                tw, th = min(self.buf_w, window.w - u), min(self.buf_h, window.h - v)
                if K is None:
                    self._set_crop(window.u0 + u, window.v0 + v, tw, th)
                    c, d = self._draw(data, self.crop_id, tw, th, rgb)
                else:
                    c, d = self._draw(data, self.main_id, tw, th, rgb, (window.u0 + u, window.v0 + v, K))
                out[v:v + th, u:u + tw] = d
                if rgb:
                    color[v:v + th, u:u + tw] = c
        return color, out

    def _set_crop(self, u0: int, v0: int, w: int, h: int) -> None:
        if not self._has_intrinsics:
            raise ValueError("the model's cameras have no intrinsics: pass K")
        m, c = self.model, self.crop_id
        cx, cy = self._cx - u0, self._cy - v0
        m.cam_sensorsize[c] = [w / 1000.0, h / 1000.0]
        m.cam_resolution[c] = [w, h]
        m.cam_intrinsic[c] = [self._fx / 1000.0, self._fy / 1000.0, (w / 2.0 - 0.5 - cx) / 1000.0,
                              (h / 2.0 - 0.5 - cy) / 1000.0]


def _set_frustum(scn: mujoco.MjvScene, u0: int, v0: int, K: np.ndarray, w: int, h: int) -> None:
    """Give the scene cameras the frustum of the ``w`` x ``h`` window at (u0, v0) of an image with intrinsics
    ``K`` (pixel centres at integer u = fx X/Z + cx)."""
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    for cam in scn.camera:  # mjr_render averages the two (stereo) scene cameras
        n = cam.frustum_near
        left, right = n * (u0 - 0.5 - cx) / fx, n * (u0 + w - 0.5 - cx) / fx
        cam.frustum_center = 0.5 * (left + right)
        cam.frustum_width = 0.5 * (right - left)
        cam.frustum_top = -n * (v0 - 0.5 - cy) / fy
        cam.frustum_bottom = -n * (v0 + h - 0.5 - cy) / fy
