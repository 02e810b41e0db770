"""The one MuJoCo scene builder: scene description -> MuJoCo model, built in code with MjSpec: a textured table,
the objects (mocap bodies, so any pose can be set per frame), lights, and the camera (a mocap body whose frame is
the OpenCV camera frame) with an exact pinhole K. Every off-screen scene of the project starts from
:func:`offscreen_spec`."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from poserender.backend import mujoco
from poserender.camera import R_CV_MJ, configure_camera, rotation_to_quat_wxyz
from poserender.library import ObjectModel
from poserender.renderer import GROUP_SCENERY, GROUP_TARGET

TABLE_HALF = (0.6, 0.6, 0.02)  # m; the table top is the plane z = 0
ZNEAR, ZFAR = 0.005, 20.0  # m, the clip planes of the dataset scenes


def offscreen_spec(name: str, buffer_w: int, buffer_h: int, znear: float = ZNEAR, zfar: float = ZFAR
                   ) -> mujoco.MjSpec:
    """An empty MjSpec set up for exact off-screen renders, the one place of these settings: a
    ``buffer_w`` x ``buffer_h`` off-screen buffer, no multisampling (a resolved multisample depth sits a
    fraction of a pixel off the pixel centre) and clip planes ``znear`` / ``zfar`` in metres (extent 1)."""
    s = mujoco.MjSpec()
    s.modelname = name
    s.visual.global_.offwidth = int(buffer_w)
    s.visual.global_.offheight = int(buffer_h)
    s.visual.quality.offsamples = 0
    s.stat.extent = 1.0
    s.visual.map.znear = float(znear)
    s.visual.map.zfar = float(zfar)
    return s


@dataclass(frozen=True)
class LightSpec:
    """A directional light from ``direction`` (pointing from the light into the scene)."""

    direction: tuple[float, float, float] = (0.3, 0.2, -1.0)
    diffuse: tuple[float, float, float] = (0.6, 0.6, 0.6)


@dataclass(frozen=True)
class BoxSpec:
    """A uniform-colour box that is scenery, not a GT target (occluders, distractors)."""

    half_size: tuple[float, float, float]
    rgba: tuple[float, float, float, float] = (0.05, 0.05, 0.05, 1.0)


@dataclass(frozen=True)
class SceneSpec:
    """Everything needed to build the model; poses come later, per frame."""

    objects: Sequence[ObjectModel]
    K: np.ndarray
    width: int
    height: int
    lights: Sequence[LightSpec] = (LightSpec(), LightSpec((-0.4, -0.3, -1.0), (0.35, 0.35, 0.35)))
    ambient: float = 0.35
    table: bool = True
    table_texture: np.ndarray | None = None
    table_rgb: tuple[float, float, float] = (0.55, 0.42, 0.3)
    boxes: Sequence[BoxSpec] = field(default_factory=tuple)
    shadows: bool = False
    background: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    # adds bodies of the caller's own (e.g. a robot for an external view) to the spec before it is compiled
    decorate: Callable[[mujoco.MjSpec], None] | None = None


def wood_texture(size: int = 256, rgb: tuple[float, float, float] = (0.55, 0.42, 0.3)) -> np.ndarray:
    """A deterministic wood-grain-like table texture (size x size x 3, uint8)."""
    y, x = np.mgrid[0:size, 0:size] / size
    warp = 0.6 * np.sin(2 * np.pi * 1.5 * y) + 0.15 * np.sin(2 * np.pi * 5 * y)
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (5 * x + warp))
    shade = 0.82 + 0.18 * grain
    img = np.stack([shade * c for c in rgb], axis=-1)
    return np.clip(img * 255, 0, 255).astype(np.uint8)


def random_table_texture(rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """A random table appearance for detector training: a random colour with wood grain, checks or noise."""
    rgb = tuple(rng.uniform(0.15, 0.9, 3))
    kind = rng.integers(3)
    if kind == 0:
        return wood_texture(size, rgb)
    y, x = np.mgrid[0:size, 0:size]
    if kind == 1:
        n = int(rng.integers(2, 9))
        shade = 0.7 + 0.3 * (((x * n // size) + (y * n // size)) % 2)
    else:
        coarse = rng.uniform(0.6, 1.0, (16, 16))
        shade = np.kron(coarse, np.ones((size // 16, size // 16)))
    img = np.stack([shade * c for c in rgb], axis=-1)
    return np.clip(img * 255, 0, 255).astype(np.uint8)


def _add_texture(spec: mujoco.MjSpec, name: str, image: np.ndarray) -> None:
    img = np.ascontiguousarray(image[..., :3], dtype=np.uint8)
    tex = spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_2D, width=img.shape[1],
                           height=img.shape[0], nchannel=3)
    tex.data = img.tobytes()


def _add_material(spec: mujoco.MjSpec, name: str, texture: str | None, rgba=(1, 1, 1, 1), texrepeat=(1, 1)):
    mat = spec.add_material(name=name, rgba=list(rgba), texrepeat=list(texrepeat), specular=0.2, shininess=0.3)
    if texture is not None:
        textures = list(mat.textures)
        textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture
        mat.textures = textures
    return mat


class BuiltScene:
    """The compiled model plus the handles needed to pose it: ``set_poses(T_wc, T_wo)`` per frame."""

    def __init__(self, spec: SceneSpec) -> None:
        self.spec = spec
        buf = max(spec.width, spec.height, 640)
        s = offscreen_spec("synth_scene", buf, buf)
        s.visual.headlight.ambient = [spec.ambient] * 3
        s.visual.headlight.diffuse = [0.25] * 3
        s.visual.headlight.specular = [0.0] * 3
        s.visual.quality.shadowsize = 2048 if spec.shadows else 0
        s.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        world = s.worldbody
        if spec.background is not None:
            s.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                          builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=64, height=64,
                          rgb1=list(spec.background[0]), rgb2=list(spec.background[1]))
        for i, light in enumerate(spec.lights):
            d = np.asarray(light.direction, dtype=float)
            d = d / np.linalg.norm(d)
            world.add_light(name=f"light{i}", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                            pos=(-2.0 * d).tolist(), dir=d.tolist(), diffuse=list(light.diffuse),
                            castshadow=spec.shadows)
        if spec.table:
            _add_texture(s, "table_tex", spec.table_texture if spec.table_texture is not None
                         else wood_texture(rgb=spec.table_rgb))
            _add_material(s, "table_mat", "table_tex", texrepeat=(2, 2))
            world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(TABLE_HALF),
                           pos=[0, 0, -TABLE_HALF[2]], material="table_mat", group=GROUP_SCENERY,
                           contype=0, conaffinity=0)
        self.box_bodies = []
        for i, box in enumerate(spec.boxes):
            b = world.add_body(name=f"box{i}", mocap=True, pos=[0, 0, -50])
            b.add_geom(name=f"box{i}_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(box.half_size),
                       rgba=list(box.rgba), group=GROUP_SCENERY, contype=0, conaffinity=0)
            self.box_bodies.append(f"box{i}")
        mesh_done: set[int] = set()
        for inst, obj in enumerate(spec.objects):
            if obj.obj_id not in mesh_done:
                mesh_done.add(obj.obj_id)
                self._add_object_assets(s, obj)
            b = world.add_body(name=f"obj{inst}", mocap=True, pos=[0, 0, -50])
            b.add_geom(name=f"obj{inst}_geom", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"mesh{obj.obj_id}",
                       material=f"mat{obj.obj_id}", group=GROUP_TARGET, contype=0, conaffinity=0)
        cam_body = world.add_body(name="camera", mocap=True)
        for name in ("main", "crop"):
            cam = cam_body.add_camera(name=name, quat=rotation_to_quat_wxyz(R_CV_MJ).tolist())
            configure_camera(cam, spec.K, spec.width, spec.height)
        if spec.decorate is not None:
            spec.decorate(s)
        self.model = s.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        body_id = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        self.object_mocap = np.array([m.body_mocapid[body_id(f"obj{i}")] for i in range(len(spec.objects))],
                                     dtype=int)
        self.object_geoms = [np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"obj{i}_geom")])
                             for i in range(len(spec.objects))]
        self.box_mocap = np.array([m.body_mocapid[body_id(n)] for n in self.box_bodies], dtype=int)
        self.camera_mocap = m.body_mocapid[body_id("camera")]

    @staticmethod
    def _add_object_assets(s: mujoco.MjSpec, obj: ObjectModel) -> None:
        texname = None
        if obj.texture is not None and obj.uv is not None:
            texname = f"tex{obj.obj_id}"
            _add_texture(s, texname, obj.texture)
        rgba = (1, 1, 1, 1) if texname else tuple(obj.rgba)
        _add_material(s, f"mat{obj.obj_id}", texname, rgba=rgba)
        kwargs = dict(name=f"mesh{obj.obj_id}", uservert=np.asarray(obj.vertices, float).reshape(-1).tolist(),
                      userface=np.asarray(obj.faces, int).reshape(-1).tolist())
        if texname:
            uv = np.asarray(obj.uv, float).copy()
            uv[:, 1] = 1.0 - uv[:, 1]  # MuJoCo's texture v axis points down the image
            kwargs["usertexcoord"] = uv.reshape(-1).tolist()
        s.add_mesh(**kwargs)

    def set_poses(self, T_wc: np.ndarray, T_wo: Sequence[np.ndarray],
                  T_wb: Sequence[np.ndarray | None] = ()) -> None:
        """Pose the camera (OpenCV frame in world), every object and the scenery boxes (None = hidden)."""
        d = self.data
        d.mocap_pos[self.camera_mocap] = T_wc[:3, 3]
        d.mocap_quat[self.camera_mocap] = rotation_to_quat_wxyz(T_wc[:3, :3])
        for mid, T in zip(self.object_mocap, T_wo, strict=True):
            d.mocap_pos[mid] = T[:3, 3]
            d.mocap_quat[mid] = rotation_to_quat_wxyz(T[:3, :3])
        for i, mid in enumerate(self.box_mocap):
            T = T_wb[i] if i < len(T_wb) else None
            if T is None:
                d.mocap_pos[mid] = [0, 0, -50]
            else:
                d.mocap_pos[mid] = T[:3, 3]
                d.mocap_quat[mid] = rotation_to_quat_wxyz(T[:3, :3])
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_camlight(self.model, d)
