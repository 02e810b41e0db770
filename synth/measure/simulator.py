"""A CosyPose-like per-frame pose estimator, simulated from a dataset's ground truth.

Per frame and GT instance (the instance index of ``scene_gt.json``, stable over a scene, is the object track):

1. **Detection** with probability ``p = p_max * vis * size * trunc * blur * speed`` (see
   :class:`synth.measure.profile.DetectionModel`), decided by an AR(1) Gaussian latent per track through a
   Gaussian copula so that misses come in stretches; nothing is detected with ``px_count_visib == 0``.
2. **Pose error** of a detection: translation ``R_cc' diag(s_xy, s_xy, s_z) z_t`` with C' the frame at the
   camera origin whose z axis is the ray to the object centre, rotation ``R_co Exp(s_r z_r)`` (object frame);
   ``s(n_px) = a exp(-b n_px)`` with the GT's visible pixel count; ``z`` is a standard-normal AR(1) process per
   track (stationary variance 1, so the marginal sigmas are exactly ``s``).
3. **Gross errors**, a Markov switching state per track: flip to a near-symmetric pose, depth scale along the
   ray, confusion with another instance of the same label.
4. **False positives**: wrong-label detections at or near a GT instance (Markov per track), spurious ones
   (Poisson per frame) at random places.
5. **Score**: a logistic of a noisy latent quality (visibility, pose error, gross / false-positive flags).

How errors persist (``temporal.process``):

- ``frame`` (the default; profiles written before the key existed): ``z`` is an AR(1) process over frames and
  the gross-error / wrong-label states are Markov chains with mean durations in frames, optionally shortened by
  the view change per frame (``temporal.view_deg``).
- ``view``: what the estimator gets wrong is what the image shows, so errors are tied to the view, not to the
  clock. Per instance, random fields of the view (:mod:`synth.measure.viewfield`, drawn once from the scene's
  generator) give ``z = sqrt(1 - iid) f(view) + sqrt(iid) e_t`` per error axis, ``e_t`` independent per frame;
  an object that returns to a view gets its old error back, one that turns decorrelates at the rate it turns.
  The gross-error state is tied to view REGIONS, not to frame counts: a latent field ``g`` of the view (plus
  its own small independent part) puts the detection in a gross mode where ``Phi(g) > 1 - fraction * boost``;
  a second field picks which mode (in proportion to the modes' fractions) and a third the flip / depth /
  confusion parameters, so a region of views where the estimator flips a box always flips it the same way.
  Stretches therefore last as long as the view stays in the region (short for a fast-turning object, the
  whole sequence for a still one), and their rate follows the view change per frame by construction; the
  fractions stay those of the profile, raised by occlusion and blur through ``boost``. Wrong-label
  detections likewise follow a field. This is chosen over scaling Markov switching rates by the view change
  because it gives the same answer for the same view seen twice, which a rate model cannot.

Frames: ``T_co`` object in camera (metres, OpenCV camera), ``T_wc`` camera in world. Randomness comes from one
``numpy.random.Generator`` per scene, seeded from ``SeedSequence(seed, spawn_key=(scene_id,))`` (the child
``spawn`` would give), so a scene's measurements do not depend on which other scenes are measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from posebop.models import ModelInfo
from posecore.geometry import ray_frame, relative_rotation_angle
from synth.measure.profile import GrossMode, GrossModel, Profile, SigmaModel, SizeModel
from synth.measure.viewfield import RandomViewField, view_rotation

# Error kinds recorded per row in the sidecar's ``sim.error`` column.
OK, FLIP, DEPTH, CONFUSION, WRONG_LABEL, SPURIOUS = 0, 1, 2, 3, 4, 5
ERROR_NAMES = ("ok", "flip", "depth", "confusion", "wrong_label", "spurious")


def sigma(m: SigmaModel, n_px: float) -> float:
    """``max(scale * a * exp(-b * n_px), min)`` (``form: exp``) or ``max(scale * a * (1 + n_px / px_ref) **
    -power, min)`` (``form: power``), m or rad; negative pixel counts count as 0."""
    n = max(float(n_px), 0.0)
    if m.form == "power":
        return max(m.scale * m.a * (1.0 + n / m.px_ref) ** -m.power, m.min)
    return max(m.scale * m.a * math.exp(-m.b * n), m.min)


def student_t_scores(z: np.ndarray, dof: float) -> np.ndarray:
    """Standard-normal scores mapped through the normal CDF to Student-t quantiles with ``dof`` degrees of
    freedom, rescaled to unit variance (a Gaussian copula: correlations kept, tails heavy)."""
    from scipy.special import ndtr
    from scipy.stats import t as student_t

    z = np.asarray(z, float)
    # from the lower tail on both sides (ndtr(z) rounds to 1 from z ~ 8); |z| capped where ndtr(-|z|) underflows
    q = np.sign(z) * -student_t.ppf(ndtr(-np.minimum(np.abs(z), 37.0)), dof)
    return q * math.sqrt((dof - 2.0) / dof)


def size_multiplier(m: SizeModel, n_px: float, pixel_scale: float) -> float:
    """``SizeModel``'s ``m(n)``: the factor on the gross-error and wrong-label rates of an estimate with ``n_px``
    visible pixels (1 when the model is off); ``pixel_scale``: the dataset's median visible pixel count."""
    if not m.enabled:
        return 1.0
    mid = m.px_mid * (pixel_scale if m.relative else 1.0)
    x = (math.log(max(float(n_px), 1.0)) - math.log(mid)) / m.width
    return m.floor + (1.0 - m.floor) * _sigmoid(-x)


def _sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x)) if x > -700 else 0.0


def _phi(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


@dataclass(frozen=True)
class ObjectShape:
    """What the flips need: ``kind`` ('box' or 'revolution') and, for revolution, the model-frame ``axis``."""

    kind: str
    axis: int = 2


def object_shape(obj_id: int, info: ModelInfo | None) -> ObjectShape:
    """Shape class of an object: the HOPE catalog's kind when ``obj_id`` is a HOPE id whose catalog size matches
    ``info`` (within 5 %), else inferred from the bounding box: two sizes within 10 % make a solid of revolution
    about the third axis, otherwise a box."""
    from poserender.catalog import HOPE_OBJECTS, REVOLUTION_KINDS

    size = None if info is None else np.asarray(info.bbox_size, float)
    if 1 <= obj_id <= len(HOPE_OBJECTS):
        o = HOPE_OBJECTS[obj_id - 1]
        if size is None or np.allclose(size, o.size, rtol=0.05):
            return ObjectShape("revolution", 2) if o.kind in REVOLUTION_KINDS else ObjectShape("box")
    if size is None:
        return ObjectShape("box")
    for ax in range(3):
        i, j = [k for k in range(3) if k != ax]
        if abs(size[i] - size[j]) <= 0.1 * max(size[i], size[j]):
            return ObjectShape("revolution", ax)
    return ObjectShape("box")


@dataclass(frozen=True)
class FrameInput:
    """Ground truth of one image as the simulator needs it. Per instance arrays are indexed by gt id.

    ``T_co`` (n,4,4; m), ``obj_ids`` (n,), ``visib`` (visib_fract), ``px`` (px_count_visib), ``trunc``
    (fraction of the projection outside the image), ``bbox`` (n,4; x, y, w, h px), ``speed_px`` (blur length of
    the object centre during the exposure, px), ``blurred`` (the frame's flag), ``K`` (3x3)."""

    im_id: int
    T_co: np.ndarray
    obj_ids: np.ndarray
    visib: np.ndarray
    px: np.ndarray
    trunc: np.ndarray
    bbox: np.ndarray
    speed_px: np.ndarray
    blurred: bool
    K: np.ndarray
    width: int
    height: int


@dataclass
class SimDetection:
    """One simulated estimate: ``T_co`` (m), score, visible pixel count and bbox reported with it, the GT id it
    came from (-1 for spurious) and its error kind (see ``ERROR_NAMES``)."""

    obj_id: int
    T_co: np.ndarray
    score: float
    n_px: float
    bbox: tuple[int, int, int, int]
    gt_id: int
    error: int


@dataclass
class _Track:
    u_det: float
    z: np.ndarray  # (6,) standardised error [t_c'(3); rot(3)]
    state: int = OK
    flip_R: np.ndarray = field(default_factory=lambda: np.eye(3))
    depth_scale: float = 1.0
    confuse_with: int = -1
    wrong_on: bool = False
    wrong_label: int = 0
    wrong_R: np.ndarray = field(default_factory=lambda: np.eye(3))
    wrong_dt: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R_view: np.ndarray | None = None  # object orientation in C' at the previous frame
    decay: float = 1.0  # this frame's view decorrelation factor exp(-dtheta / view_deg)
    field: RandomViewField | None = None  # process 'view': this instance's fields of the view


def _rates(mode: GrossMode, total: float, decay: float = 1.0) -> tuple[float, float]:
    """(enter, leave) per frame so that the stationary fraction is ``mode.fraction`` given all modes' ``total``;
    a stretch goes on with probability ``(1 - 1 / mean_frames) * decay`` (``TemporalModel``)."""
    leave = 1.0 - (1.0 - 1.0 / mode.mean_frames) * decay
    enter = leave * mode.fraction / max(1.0 - total, 1e-6)
    return min(enter, 1.0), leave


def _depth_scale(g: GrossModel, n: float) -> float:
    """Scale of a depth error along the ray from a standard-normal draw ``n`` (``GrossModel``), at least 0.2."""
    d = g.depth_sigma * n
    if g.depth_min > 0:
        d += math.copysign(g.depth_min, n)
    return float(max(1.0 + d, 0.2))


class SceneSimulator:
    """Simulates one scene's estimates frame by frame (call :meth:`frame` in image order)."""

    def __init__(self, profile: Profile, infos: dict[int, ModelInfo], rng: np.random.Generator,
                 pixel_scale: float | None = None):
        self.p = profile
        # the size model's pixel scale (SizeModel): the dataset's, else the profile's stand-in
        self.pixel_scale = float(pixel_scale) if pixel_scale else profile.size.reference_px
        self.infos = infos
        # independent streams, so that changing one part of a profile leaves the others' draws unchanged
        self.rng, self.rng_noise, self.rng_score, self.rng_fp = rng.spawn(4)
        self.labels = np.array(sorted(infos), dtype=np.int64)
        self.tracks: dict[int, _Track] = {}
        self.shapes: dict[int, ObjectShape] = {}
        g = profile.gross
        self._total = g.flip.fraction + g.depth.fraction + g.confusion.fraction
        self._modes = {FLIP: g.flip, DEPTH: g.depth, CONFUSION: g.confusion}
        self._view_rad = math.radians(profile.temporal.view_deg)
        self._by_view = profile.temporal.process == "view"
        if self._by_view:
            # a stream of its own, spawned after the four above so that those draw as before
            (self.rng_view,) = rng.spawn(1)
            v = profile.temporal.view
            self._fields = (v.x, v.y, v.z, v.rot, v.gross, v.wrong_label)
            # field components: noise x, y, z, rot (3); gross state, mode, parameter, depth; wrong-label state
            self._counts = (1, 1, 1, 3, 4, 1)
            iid = np.array([v.x.iid, v.y.iid, v.z.iid, v.rot.iid, v.rot.iid, v.rot.iid])
            self._w_field, self._w_iid = np.sqrt(1.0 - iid), np.sqrt(iid)

    def _shape(self, obj_id: int) -> ObjectShape:
        if obj_id not in self.shapes:
            self.shapes[obj_id] = object_shape(obj_id, self.infos.get(obj_id))
        return self.shapes[obj_id]

    def _flip_rotation(self, obj_id: int) -> np.ndarray:
        sh = self._shape(obj_id)
        axis = np.zeros(3)
        if sh.kind == "revolution":
            lo = math.radians(self.p.gross.flip_min_deg)
            axis[sh.axis] = self.rng.uniform(lo, 2 * math.pi - lo)
        else:
            axis[int(self.rng.integers(3))] = math.pi
        return Rotation.from_rotvec(axis).as_matrix()

    def _track(self, gt_id: int) -> _Track:
        if gt_id not in self.tracks:
            tr = _Track(u_det=float(self.rng.standard_normal()), z=self.rng_noise.standard_normal(6))
            if self._by_view:
                (rng,) = self.rng_view.spawn(1)  # one child per instance, in creation (gt id) order
                tr.field = RandomViewField(self._fields, self._counts, self.p.temporal.view.features, rng)
            self.tracks[gt_id] = tr
        return self.tracks[gt_id]

    def detection_probability(self, fr: FrameInput, i: int) -> float:
        """Per-frame detection probability of GT instance ``i`` (before the temporal copula)."""
        d = self.p.detection
        vis, px = float(fr.visib[i]), float(fr.px[i])
        if px <= 0 or vis <= 0:
            return 0.0
        p = d.p_max * _sigmoid((vis - d.visib_mid) / d.visib_width)
        p *= _sigmoid((math.log(px) - math.log(d.px_mid)) / d.px_width)
        p *= 1.0 - d.truncation_penalty * float(np.clip(fr.trunc[i], 0.0, 1.0))
        if fr.blurred:
            p *= d.blur_factor
        p *= math.exp(-float(fr.speed_px[i]) / d.speed_px_scale)
        return p

    def _step_gross(self, tr: _Track, fr: FrameInput, i: int, same_label: list[int]) -> None:
        g = self.p.gross
        boost = 1.0 + g.occlusion_boost * (1.0 - float(np.clip(fr.visib[i], 0, 1)))
        boost *= size_multiplier(self.p.size, fr.px[i], self.pixel_scale)
        if fr.blurred:
            boost *= 1.0 + g.blur_boost
        if tr.state != OK:
            if self.rng.random() < _rates(self._modes[tr.state], self._total, tr.decay)[1] or (tr.state == CONFUSION and
                                                                  tr.confuse_with not in same_label):
                tr.state = OK
            return
        u = self.rng.random()
        acc = 0.0
        for kind in (FLIP, DEPTH, CONFUSION):
            acc += min(_rates(self._modes[kind], self._total, tr.decay)[0] * boost, 1.0)
            if u < acc:
                if kind == CONFUSION and not same_label:
                    return
                tr.state = kind
                if kind == FLIP:
                    tr.flip_R = self._flip_rotation(int(fr.obj_ids[i]))
                elif kind == DEPTH:
                    tr.depth_scale = _depth_scale(g, float(self.rng.standard_normal()))
                else:
                    tr.confuse_with = int(same_label[int(self.rng.integers(len(same_label)))])
                return

    def _score(self, vis: float, err: float, gross: bool, fp: bool) -> float:
        s = self.p.score
        logit = (s.bias + s.visib_gain * (vis - 0.5) - s.error_gain * err - s.gross_penalty * gross
                 - s.fp_penalty * fp + s.noise * float(self.rng_score.standard_normal()))
        return round(_sigmoid(logit), 6)

    def frame(self, fr: FrameInput) -> list[SimDetection]:
        """Estimates for one image (instances in gt-id order, then false positives)."""
        p = self.p
        out: list[SimDetection] = []
        rho_d, rho_n = p.detection.correlation, p.noise.correlation
        n = len(fr.obj_ids)
        visible = [i for i in range(n) if fr.px[i] > 0 and fr.visib[i] > 0]
        for i in range(n):
            tr = self._track(i)
            self._step_view(tr, np.asarray(fr.T_co[i], float))
            # latent processes evolve every frame, detected or not
            r_d, r_n = rho_d * tr.decay, rho_n * tr.decay
            tr.u_det = r_d * tr.u_det + math.sqrt(1 - r_d**2) * float(self.rng.standard_normal())
            same = [j for j in visible if j != i and fr.obj_ids[j] == fr.obj_ids[i]]
            if self._by_view:
                self._step_by_view(tr, fr, i, same)
            else:
                tr.z = r_n * tr.z + math.sqrt(1 - r_n**2) * self.rng_noise.standard_normal(6)
                self._step_gross(tr, fr, i, same)
                self._step_wrong(tr, fr, i)
            if i not in visible:
                continue
            if _phi(tr.u_det) < self.detection_probability(fr, i):
                out.append(self._estimate(tr, fr, i))
            if tr.wrong_on and fr.visib[i] >= 0.05:
                out.append(self._wrong_label(tr, fr, i))
        k = int(self.rng_fp.poisson(p.false_positives.spurious_rate))
        for _ in range(k):
            out.append(self._spurious(fr))
        return out

    def _step_view(self, tr: _Track, T_co: np.ndarray) -> None:
        """This frame's view ``R_view`` (process 'view') and decorrelation factor from the object's view change
        (``TemporalModel.view_deg``)."""
        if self._view_rad <= 0.0 and not self._by_view:
            return
        R_view = view_rotation(T_co)
        if self._view_rad <= 0.0:
            tr.R_view = R_view
            return
        tr.decay = 1.0 if tr.R_view is None else math.exp(-relative_rotation_angle(tr.R_view, R_view) / self._view_rad)
        tr.R_view = R_view

    def _step_by_view(self, tr: _Track, fr: FrameInput, i: int, same_label: list[int]) -> None:
        """``temporal.process: view``: this frame's error, gross state and wrong-label state from the instance's
        fields at its current view (module docstring)."""
        assert tr.field is not None and tr.R_view is not None
        f = tr.field(tr.R_view)
        tr.z = self._w_field * f[:6] + self._w_iid * self.rng_noise.standard_normal(6)
        e_gross, e_wrong = self.rng_view.standard_normal(2)
        v, g = self.p.temporal.view, self.p.gross
        # gross state: the latent's upper tail, widened by occlusion and blur as the frame process's entry rates
        boost = 1.0 + g.occlusion_boost * (1.0 - float(np.clip(fr.visib[i], 0, 1)))
        if fr.blurred:
            boost *= 1.0 + g.blur_boost
        size = size_multiplier(self.p.size, fr.px[i], self.pixel_scale)
        boost *= size
        latent = math.sqrt(1.0 - v.gross.iid) * f[6] + math.sqrt(v.gross.iid) * e_gross
        tr.state = OK
        if self._total > 0 and _phi(latent) > 1.0 - min(self._total * boost, 0.999):
            pick, param = _phi(f[7]) * self._total, _phi(f[8])
            kind = FLIP if pick < g.flip.fraction else DEPTH if pick < g.flip.fraction + g.depth.fraction \
                else CONFUSION
            if kind == FLIP:
                tr.flip_R = self._flip_from(int(fr.obj_ids[i]), param)
            elif kind == DEPTH:
                tr.depth_scale = _depth_scale(g, float(f[9]))
            elif same_label:
                tr.confuse_with = int(same_label[min(int(param * len(same_label)), len(same_label) - 1)])
            if kind != CONFUSION or same_label:
                tr.state = kind
        m = self.p.false_positives.wrong_label
        latent = math.sqrt(1.0 - v.wrong_label.iid) * f[10] + math.sqrt(v.wrong_label.iid) * e_wrong
        on = m.fraction > 0 and _phi(latent) > 1.0 - m.fraction * size and len(self.labels) > 1
        if on and not tr.wrong_on:  # a new stretch: its label and offset
            others = self.labels[self.labels != fr.obj_ids[i]]
            tr.wrong_label = int(others[int(self.rng_view.integers(len(others)))])
            tr.wrong_R = Rotation.from_rotvec(self.rng_view.normal(0.0, 0.5, 3)).as_matrix()
            tr.wrong_dt = self.rng_view.normal(0.0, self.p.false_positives.near_sigma, 3)
        tr.wrong_on = on

    def _flip_from(self, obj_id: int, u: float) -> np.ndarray:
        """The flip of ``_flip_rotation`` chosen by ``u`` in [0, 1] instead of a random draw."""
        sh = self._shape(obj_id)
        axis = np.zeros(3)
        if sh.kind == "revolution":
            lo = math.radians(self.p.gross.flip_min_deg)
            axis[sh.axis] = lo + u * (2 * math.pi - 2 * lo)
        else:
            axis[min(int(3 * u), 2)] = math.pi
        return Rotation.from_rotvec(axis).as_matrix()

    def _estimate(self, tr: _Track, fr: FrameInput, i: int) -> SimDetection:
        p = self.p
        src = tr.confuse_with if tr.state == CONFUSION else i
        T = np.array(fr.T_co[src], dtype=np.float64)
        n_px = float(fr.px[i])
        f = p.noise.blur_scale if fr.blurred else 1.0
        if p.noise.occlusion_scale > 0:
            f *= 1.0 + p.noise.occlusion_scale * (1.0 - float(np.clip(fr.visib[i], 0.0, 1.0)))
        if p.noise.truncation_scale > 0:
            f *= 1.0 + p.noise.truncation_scale * float(np.clip(fr.trunc[i], 0.0, 1.0))
        s_xy, s_z, s_r = (f * sigma(p.noise.xy, n_px), f * sigma(p.noise.z, n_px), f * sigma(p.noise.rot, n_px))
        z = tr.z if p.noise.tail_dof <= 0 else student_t_scores(tr.z, p.noise.tail_dof)
        t = T[:3, 3]
        axes = ray_frame(t) if p.noise.frame == "cprime" else np.eye(3)
        T[:3, 3] = t + axes @ (np.array([s_xy, s_xy, s_z]) * z[:3])
        T[:3, :3] = T[:3, :3] @ Rotation.from_rotvec(s_r * z[3:]).as_matrix()
        if tr.state == FLIP:
            T[:3, :3] = T[:3, :3] @ tr.flip_R
        elif tr.state == DEPTH:
            T[:3, 3] *= tr.depth_scale
        err = float(np.linalg.norm(z)) / math.sqrt(6.0)
        score = self._score(float(fr.visib[i]), err, tr.state != OK, False)
        bbox = tuple(int(v) for v in fr.bbox[src if tr.state == CONFUSION else i])
        return SimDetection(int(fr.obj_ids[i]), T, score, float(fr.px[src]), bbox, i, tr.state)

    def _step_wrong(self, tr: _Track, fr: FrameInput, i: int) -> None:
        m = self.p.false_positives.wrong_label
        enter, leave = _rates(m, m.fraction, tr.decay)
        enter *= size_multiplier(self.p.size, fr.px[i], self.pixel_scale)
        if tr.wrong_on:
            if self.rng.random() < leave:
                tr.wrong_on = False
            return
        if self.rng.random() < enter and len(self.labels) > 1:
            others = self.labels[self.labels != fr.obj_ids[i]]
            tr.wrong_on = True
            tr.wrong_label = int(others[int(self.rng.integers(len(others)))])
            tr.wrong_R = Rotation.from_rotvec(self.rng.normal(0.0, 0.5, 3)).as_matrix()
            tr.wrong_dt = self.rng.normal(0.0, self.p.false_positives.near_sigma, 3)

    def _wrong_label(self, tr: _Track, fr: FrameInput, i: int) -> SimDetection:
        T = np.array(fr.T_co[i], dtype=np.float64)
        T[:3, :3] = T[:3, :3] @ tr.wrong_R
        T[:3, 3] = T[:3, 3] + tr.wrong_dt
        score = self._score(float(fr.visib[i]), 1.0, False, True)
        return SimDetection(tr.wrong_label, T, score, float(fr.px[i]), tuple(int(v) for v in fr.bbox[i]), i,
                            WRONG_LABEL)

    def _spurious(self, fr: FrameInput) -> SimDetection:
        fp = self.p.false_positives
        obj = int(self.labels[int(self.rng_fp.integers(len(self.labels)))]) if len(self.labels) else 1
        u = self.rng_fp.uniform(0, fr.width)
        v = self.rng_fp.uniform(0, fr.height)
        z = self.rng_fp.uniform(*fp.spurious_depth)
        ray = np.linalg.solve(fr.K, np.array([u, v, 1.0]))
        T = np.eye(4)
        T[:3, 3] = ray * z
        q = self.rng_fp.standard_normal(4)
        T[:3, :3] = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
        info = self.infos.get(obj)
        diam = info.diameter if info is not None else 0.1
        r_px = 0.5 * fr.K[0, 0] * diam / z * 0.7
        n_px = float(round(math.pi * r_px**2))
        bbox = (int(u - r_px), int(v - r_px), int(2 * r_px), int(2 * r_px))
        score = self._score(0.5, 1.0, False, True)
        return SimDetection(obj, T, score, n_px, bbox, -1, SPURIOUS)
