"""SO(3) / SE(3) maths for the whole project: the one owner of rotations, poses, twists and quaternions.

Conventions (docs/conventions.md):
- Poses are 4x4 ``T_ab`` (maps frame-b coordinates to frame a), metres; rotations 3x3 ``R_ab``.
- Rotation vectors are ``angle * axis`` (rad); ``so3_exp(r)`` is the rotation about ``axis`` by ``angle``.
- Twists are ``xi = [omega; v]`` (rad, m), rotation first: GTSAM's Pose3 order, so
  ``se3_exp(xi) == gtsam.Pose3.Expmap(xi).matrix() == pinocchio.exp6(np.r_[v, omega])`` (pinocchio's Motion is
  ``[v; omega]``). Adjoints and covariances use the same order.
- Quaternions: the project's own are scalar-first ``[w, x, y, z]`` (every function that takes or returns one says
  ``wxyz`` in its name); scipy's are scalar-last ``[x, y, z, w]`` (:func:`quat_xyzw_to_wxyz` and
  :func:`quat_wxyz_to_xyzw` convert). ``quat_mul_wxyz(a, b)`` composes like matrices: ``R(a b) = R(a) R(b)``.
  The DMP literature (Ude et al. 2014) writes the quaternion logarithm as the *half* rotation vector,
  ``log(q) = arccos(w) u / |u|``: :func:`quat_log_wxyz` / :func:`quat_exp_wxyz` follow it, and
  :func:`quat_to_rotvec_wxyz` / :func:`quat_from_rotvec_wxyz` are the full-angle versions (``2 log``).
- Functions accept a leading batch dimension where their docstring shows ``(...)`` shapes.

Library first: logs of many rotations and the SE(3) log go through scipy (``scipy.spatial.transform``). The
numpy kernels written out here are kept for one of two measured reasons (BENCHMARKS.md, "Geometry kernels"):
they are faster where a hot loop calls them (``se3_exp_batch``: the 1 kHz batched predict; ``so3_log_batch``:
the association gate), or the generated datasets' bytes depend on their exact rounding (the quaternion
kernels, ``so3_exp``, the left Jacobian and ``se3_exp``, used by the DMP object paths and the robot camera
paths: scipy's versions differ in the last bits, which would change every ground-truth pose written). Each is
tested against scipy or pinocchio to 1e-12 (tests/posecore/test_geometry.py). MuJoCo-bound quaternions use
MuJoCo's own conversion (``poserender.camera.rotation_to_quat_wxyz``), so that a body's pose is what MuJoCo
itself computes from a matrix. This module imports neither gtsam nor MuJoCo.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

_EPS = 1e-12
ROTATION_TOL = 1e-3  # default for is_rotation: max |R^T R - I| entry and |det R - 1| of an accepted rotation


# --------------------------------------------------------------------------------------------------------------
# Skew, adjoint, inverse


def skew(w: np.ndarray) -> np.ndarray:
    """Cross-product matrices (..., 3, 3) of vectors ``w`` (..., 3): ``skew(w) @ x == cross(w, x)``."""
    w = np.asarray(w, dtype=np.float64)
    if w.ndim == 1:  # the per-measurement case, in the tracker's update path: 10x cheaper than the stacking
        x, y, z = w.tolist()
        return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    x, y, z = np.moveaxis(w, -1, 0)
    zero = np.zeros_like(x)
    return np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)


def adjoint(T: np.ndarray) -> np.ndarray:
    """6x6 adjoint of the SE(3) element ``T`` for ``[omega; v]`` twists: ``[[R, 0], [skew(t) R, R]]`` (GTSAM's),
    so that ``T Exp(xi) T^-1 = Exp(adjoint(T) xi)``."""
    R = T[:3, :3]
    Ad = np.zeros((6, 6))
    Ad[:3, :3] = R
    Ad[3:, 3:] = R
    Ad[3:, :3] = skew(T[:3, 3]) @ R
    return Ad


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (4x4), exact in rotation: ``T_ba`` of ``T_ab``."""
    Ti = np.eye(4)
    R = T[:3, :3]
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ T[:3, 3]
    return Ti


# --------------------------------------------------------------------------------------------------------------
# Orthonormality


_EYE3 = np.eye(3)


def rotation_error(R: np.ndarray) -> float:
    """How far the 3x3 ``R`` is from a rotation: the larger of max |R^T R - I| entry and |det R - 1|."""
    R = np.asarray(R, dtype=np.float64)
    # the 3x3 determinant written out, on Python floats (numpy's scalars round the same; np.linalg.det costs more
    # than the rest, and the tracker checks every measurement)
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return float(max(np.abs(R.T @ R - _EYE3).max(), abs(det - 1.0)))


def is_rotation(R: np.ndarray, tol: float = ROTATION_TOL) -> bool:
    """True when ``R`` is a finite 3x3 matrix with :func:`rotation_error` below ``tol``."""
    R = np.asarray(R, dtype=np.float64)
    return bool(R.shape == (3, 3) and np.all(np.isfinite(R)) and rotation_error(R) < tol)


def nearest_rotation(R: np.ndarray) -> np.ndarray:
    """The rotation nearest the 3x3 ``R`` in the Frobenius norm (``U V^T`` of its SVD), for matrices that
    :func:`is_rotation` accepted (so the determinant is +1)."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=np.float64))
    return U @ Vt


# --------------------------------------------------------------------------------------------------------------
# SO(3)


def so3_exp(r: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of the rotation vector ``r`` (3,) (rad), Rodrigues' formula."""
    r = np.asarray(r, float)
    th = float(np.linalg.norm(r))
    K = skew(r)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + (np.sin(th) / th) * K + ((1.0 - np.cos(th)) / th**2) * K @ K


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) (rad, angle in [0, pi]) of rotation matrices (..., 3, 3) (scipy)."""
    R = np.asarray(R, dtype=np.float64)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(*R.shape[:-2], 3)


_SKEW_PLUS, _SKEW_MINUS = [7, 2, 3], [5, 6, 1]  # flat indices of R21, R02, R10 and of R12, R20, R01


def so3_log_batch(R: np.ndarray) -> np.ndarray:
    """:func:`so3_log` written out in numpy for many rotations at once (the association gate's kernel, faster
    than scipy there): angle ``atan2(sin, cos)`` from the skew part and the trace (accurate near 0), axis from
    the skew part. Near pi the axis is ill-conditioned but the angle is right, which is all the gates need
    there; at pi itself scipy gives the axis."""
    R = np.asarray(R, dtype=np.float64)
    F = R.reshape(R.shape[:-2] + (9,))  # row-major entries: the skew part's pairs in two gathers
    s = 0.5 * (F[..., _SKEW_PLUS] - F[..., _SKEW_MINUS])  # [R21 - R12, R02 - R20, R10 - R01] / 2
    sin = np.sqrt(np.add.reduce(s * s, axis=-1))  # np.linalg.norm(s, axis=-1) without its checks
    cos = 0.5 * (F[..., 0] + F[..., 4] + F[..., 8] - 1.0)
    theta = np.arctan2(sin, cos)
    scale = np.where(sin > 1e-12, theta / np.maximum(sin, 1e-300), 1.0)
    rotvec = s * scale[..., None]
    flip = (sin < 1e-6) & (cos < 0.0)  # angle ~pi: no axis in the skew part, take it from R + I
    if flip.any():
        rotvec[flip] = Rotation.from_matrix(R[flip]).as_rotvec()
    return rotvec


def so3_left_jacobian(r: np.ndarray) -> np.ndarray:
    """Left Jacobian ``J_l(r)`` (3x3) of SO(3) at the rotation vector ``r`` (3,): ``Exp(r + d) ~= Exp(J_l(r) d)
    Exp(r)``; the spatial (world-frame) angular velocity of ``Exp(r(t))`` is ``J_l(r) r'``. The right Jacobian
    is ``J_l(-r)``."""
    r = np.asarray(r, float)
    th = float(np.linalg.norm(r))
    K = skew(r)
    if th < 1e-6:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return np.eye(3) + ((1.0 - np.cos(th)) / th**2) * K + ((th - np.sin(th)) / th**3) * K @ K


def so3_left_jacobian_apply(r: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Rows ``J_l(r_k) d_k`` (n, 3) for rotation vectors ``r`` (n, 3) and vectors ``d`` (n, 3), vectorised."""
    th = np.linalg.norm(r, axis=1, keepdims=True)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    rxd = np.cross(r, d)
    return d + a * rxd + b * np.cross(r, rxd)


def so3_left_jacobian_rate(r: np.ndarray, r_dot: np.ndarray) -> np.ndarray:
    """``(d/dt J_l(r(t))) r'`` (3,) for one rotation vector ``r`` (3,) moving at ``r_dot`` (3,). With
    ``J_l d = d + A(th) r x d + B(th) r x (r x d)`` it is
    ``A' th' (r x r') + B' th' r x (r x r') + B r' x (r x r')``."""
    th = float(np.linalg.norm(r))
    rd = float(r @ r_dot)  # th * th'
    if th < 1e-2:  # series (the closed forms cancel badly here): A'/th, B'/th and B to O(th^4)
        t2 = th * th
        da, db, bb = (-1.0 / 12.0 + t2 / 180.0) * rd, (-1.0 / 60.0 + t2 / 1260.0) * rd, 1.0 / 6.0 - t2 / 120.0
    else:
        sn, cs = math.sin(th), math.cos(th)
        da = (th * sn - 2.0 * (1.0 - cs)) / th**4 * rd
        db = (th * (1.0 - cs) - 3.0 * (th - sn)) / th**5 * rd
        bb = (th - sn) / th**3
    rxd = np.cross(r, r_dot)
    return da * rxd + db * np.cross(r, rxd) + bb * np.cross(r_dot, rxd)


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle (rad, [0, pi]) of rotation matrices (..., 3, 3), from the trace."""
    R = np.asarray(R, float)
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def relative_rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (rad, [0, pi]) of ``R_a^T R_b`` for two 3x3 rotations: one pair, in scalar maths."""
    c = 0.5 * (float(np.trace(R_a.T @ R_b)) - 1.0)
    return math.acos(min(max(c, -1.0), 1.0))


def ray_frame(t_co: np.ndarray) -> np.ndarray:
    """``R_cc'`` (3x3): the paper's frame C' at the camera origin with its z axis towards the object centre
    ``t_co`` (m, camera frame). Its x axis is the camera x axis orthogonalised against the ray (camera y when
    the ray is along camera x); on the optical axis C' is the camera frame. Shared by the estimator simulator
    and the covariance fit so that both express errors in the same axes."""
    n = float(np.linalg.norm(t_co))
    z = np.array([0.0, 0.0, 1.0]) if n < 1e-9 else np.asarray(t_co, float) / n
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = ref - (ref @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


# --------------------------------------------------------------------------------------------------------------
# SE(3)


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """4x4 ``Exp(xi)`` of the twist ``xi = [omega; v]`` (6,) (rad, m); equals ``gtsam.Pose3.Expmap(xi).matrix()``."""
    xi = np.asarray(xi, float)
    w, v = xi[:3], xi[3:]
    T = np.eye(4)
    T[:3, :3] = so3_exp(w)
    T[:3, 3] = so3_left_jacobian(w) @ v
    return T


def se3_exp_batch(xi: np.ndarray) -> np.ndarray:
    """(n, 4, 4) ``Exp(xi[i])`` for (n, 6) twists ``[omega; v]``: :func:`se3_exp` for many at once (the batched
    predict's kernel)."""
    xi = np.asarray(xi, dtype=np.float64)
    n = xi.shape[0]
    w, v = xi[:, :3], xi[:, 3:]
    th2 = np.einsum("ij,ij->i", w, w)
    th = np.sqrt(th2)
    K = np.zeros((n, 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    K2 = K @ K
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    s, c = np.sin(ths), np.cos(ths)
    a = np.where(small, 1.0, s / ths)
    b = np.where(small, 0.5, (1.0 - c) / ths**2)
    d = np.where(small, 1.0 / 6.0, (ths - s) / ths**3)
    eye = np.eye(3)
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = eye + a[:, None, None] * K + b[:, None, None] * K2
    V = eye + b[:, None, None] * K + d[:, None, None] * K2
    T[:, :3, 3] = np.einsum("nij,nj->ni", V, v)
    T[:, 3, 3] = 1.0
    return T


def se3_log(T: np.ndarray) -> np.ndarray:
    """Twist ``[omega; v]`` (6,) with ``se3_exp(se3_log(T)) == T`` (rotation angle < pi)."""
    T = np.asarray(T, float)
    w = quat_to_rotvec_wxyz(matrix_to_quat_wxyz(T[:3, :3]))
    return np.concatenate([w, np.linalg.solve(so3_left_jacobian(w), T[:3, 3])])


# --------------------------------------------------------------------------------------------------------------
# Quaternions (scalar-first unless the name says xyzw)


def quat_wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Scalar-last ``[x, y, z, w]`` (scipy's order) of scalar-first quaternions (..., 4)."""
    return np.roll(np.asarray(q, dtype=np.float64), -1, axis=-1)


def quat_xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """Scalar-first ``[w, x, y, z]`` of scalar-last (scipy's) quaternions (..., 4)."""
    return np.roll(np.asarray(q, dtype=np.float64), 1, axis=-1)


def quat_mul_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of w-first quaternions (..., 4)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_conj_wxyz(q: np.ndarray) -> np.ndarray:
    """Conjugate (= inverse for unit quaternions) of w-first quaternions (..., 4)."""
    q = np.asarray(q, float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) (..., 4), either order."""
    q = np.asarray(q, float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_exp_wxyz(v: np.ndarray) -> np.ndarray:
    """Exponential of the pure quaternion ``[0, v]`` (half rotation vector, (..., 3)) -> unit w-first
    quaternion (..., 4)."""
    v = np.asarray(v, float)
    th = np.linalg.norm(v, axis=-1, keepdims=True)
    # sin(th)/th, with its Taylor series near 0
    sinc = np.where(th > 1e-8, np.sin(th) / np.maximum(th, _EPS), 1.0 - th**2 / 6.0)
    return np.concatenate([np.cos(th), sinc * v], axis=-1)


def quat_log_wxyz(q: np.ndarray) -> np.ndarray:
    """Logarithm of a unit w-first quaternion: ``arccos(w) u / |u|`` (half rotation vector, (..., 3)).

    No hemisphere flip: for ``w < 0`` the result has norm > pi/2 (a rotation of more than pi, the long way). Callers
    that want the short way choose the sign first (see :func:`quat_shortest`)."""
    q = np.asarray(q, float)
    w = np.clip(q[..., :1], -1.0, 1.0)
    u = q[..., 1:]
    n = np.linalg.norm(u, axis=-1, keepdims=True)
    th = np.arctan2(n, w)  # = arccos(w) for unit q, accurate near 0
    scale = np.where(n > 1e-12, th / np.maximum(n, _EPS), 1.0)
    return scale * u


def quat_from_rotvec_wxyz(r: np.ndarray) -> np.ndarray:
    """Unit w-first quaternion (..., 4) of the rotation vector ``r`` (..., 3) (rad)."""
    return quat_exp_wxyz(0.5 * np.asarray(r, float))


def quat_to_rotvec_wxyz(q: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3) of the unit w-first quaternion ``q``, sign as given (no short-way flip)."""
    return 2.0 * quat_log_wxyz(q)


def quat_shortest(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``q`` or ``-q`` (same rotation), whichever lies in the hemisphere of ``ref`` (dot product >= 0); either
    order, the same for both."""
    q = np.asarray(q, float)
    s = np.where(np.sum(q * np.asarray(ref, float), axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    return q * s


def quat_make_continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs along a quaternion sequence (n, 4) so consecutive quaternions have dot product >= 0."""
    q = np.array(q, float)
    for k in range(1, len(q)):
        if q[k] @ q[k - 1] < 0.0:
            q[k] = -q[k]
    return q


def quat_to_matrix_wxyz(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of w-first quaternions (..., 4) (normalised first)."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    R = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                  2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                  2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    return R.reshape(*R.shape[:-1], 3, 3)


def matrix_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """w-first unit quaternion(s) (..., 4) of rotation matrices (..., 3, 3), with ``w >= 0`` (Shepperd's method:
    the largest of the trace and the diagonal picks the stable formula), vectorised over the batch."""
    R = np.asarray(R, float)
    M = R.reshape(-1, 3, 3)
    m00, m01, m02 = M[:, 0, 0], M[:, 0, 1], M[:, 0, 2]
    m10, m11, m12 = M[:, 1, 0], M[:, 1, 1], M[:, 1, 2]
    m20, m21, m22 = M[:, 2, 0], M[:, 2, 1], M[:, 2, 2]
    tr = m00 + m11 + m22
    case = np.argmax(np.stack([tr, m00, m11, m22], axis=1), axis=1)
    out = np.empty((len(M), 4))
    with np.errstate(invalid="ignore", divide="ignore"):  # each case's formula is used only where it is stable
        s = 2.0 * np.sqrt(1.0 + tr)
        cand = [np.stack([0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s], axis=1)]
        s = 2.0 * np.sqrt(1.0 + m00 - m11 - m22)
        cand.append(np.stack([(m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s], axis=1))
        s = 2.0 * np.sqrt(1.0 + m11 - m00 - m22)
        cand.append(np.stack([(m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s], axis=1))
        s = 2.0 * np.sqrt(1.0 + m22 - m00 - m11)
        cand.append(np.stack([(m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s], axis=1))
    for i, c in enumerate(cand):
        sel = case == i
        out[sel] = c[sel]
    out[out[:, 0] < 0] *= -1.0
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return out.reshape(*R.shape[:-2], 4)


def quat_rotvec_between_wxyz(g: Sequence[float], q: Sequence[float]) -> tuple[float, float, float]:
    """Rotation vector (rad) of ``g * conj(q)`` the short way (angle <= pi) for two unit w-first quaternions of 4
    Python floats each: ``quat_to_rotvec_wxyz(quat_shortest(quat_mul_wxyz(g, quat_conj_wxyz(q)), [1, 0, 0, 0]))``
    in scalar maths, for sequential loops (the DMP integrator) where numpy's cost per call would dominate."""
    gw, gx, gy, gz = g
    qw, qx, qy, qz = q
    ew = gw * qw + gx * qx + gy * qy + gz * qz
    ex = -gw * qx + gx * qw - gy * qz + gz * qy
    ey = -gw * qy + gx * qz + gy * qw - gz * qx
    ez = -gw * qz - gx * qy + gy * qx + gz * qw
    if ew < 0.0:
        ew, ex, ey, ez = -ew, -ex, -ey, -ez
    nu = math.sqrt(ex * ex + ey * ey + ez * ez)
    sc = 2.0 * math.atan2(nu, ew) / nu if nu > 1e-12 else 2.0
    return sc * ex, sc * ey, sc * ez


def quat_step_wxyz(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float, float]:
    """``quat_normalize(quat_mul_wxyz(quat_exp_wxyz(v), q))`` for one unit w-first quaternion ``q`` (4 floats) and
    one half rotation vector ``v`` (3 floats, rad): ``q`` turned by ``Exp(2 v)`` in the world frame, in scalar
    maths (see :func:`quat_rotvec_between_wxyz`)."""
    qw, qx, qy, qz = q
    vx, vy, vz = v
    th = math.sqrt(vx * vx + vy * vy + vz * vz)
    c = math.cos(th)
    s = math.sin(th) / th if th > 1e-12 else 1.0
    dw, dx, dy, dz = c, s * vx, s * vy, s * vz
    qw, qx, qy, qz = (dw * qw - dx * qx - dy * qy - dz * qz, dw * qx + dx * qw + dy * qz - dz * qy,
                      dw * qy - dx * qz + dy * qw + dz * qx, dw * qz + dx * qy - dy * qx + dz * qw)
    nq = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return qw / nq, qx / nq, qy / nq, qz / nq


def random_quat_wxyz(rng: np.random.Generator) -> np.ndarray:
    """A uniformly distributed unit quaternion (w-first, ``w >= 0``) drawn from ``rng``."""
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def pose_from_pq_wxyz(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """4x4 poses (..., 4, 4) from translations ``p`` (..., 3) and w-first quaternions ``q`` (..., 4)."""
    p = np.asarray(p, float)
    R = quat_to_matrix_wxyz(q)
    T = np.zeros((*p.shape[:-1], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def pq_wxyz_from_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p, q)``: translations (..., 3) and w-first quaternions (..., 4, ``w >= 0``) of 4x4 poses (..., 4, 4)."""
    T = np.asarray(T, float)
    return T[..., :3, 3].copy(), matrix_to_quat_wxyz(T[..., :3, :3])


# --------------------------------------------------------------------------------------------------------------
# Point sets


def pinhole_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """The 3x3 pinhole intrinsics ``K`` (pixels) of focal lengths ``fx``, ``fy`` and principal point ``cx``, ``cy``
    (OpenCV convention: ``u = fx X/Z + cx``, pixel centres at integer coordinates)."""
    return np.array([[float(fx), 0.0, float(cx)], [0.0, float(fy), float(cy)], [0.0, 0.0, 1.0]])


def convex_hull_points(points: np.ndarray) -> np.ndarray:
    """The vertices (k, 3) of the convex hull of ``points`` (n, 3), in input units; all the points when they
    span no volume (flat, collinear or fewer than 4), where Qhull has no 3-D hull to give."""
    P = np.asarray(points, dtype=np.float64)
    if len(P) < 4:
        return P
    try:
        return P[ConvexHull(P).vertices]
    except QhullError:
        return P


def diameter(points: np.ndarray) -> float:
    """Exact largest distance between two of the points (same units), via their convex hull."""
    P = convex_hull_points(points)  # all points for flat sets: brute force on those
    best = 0.0
    for i in range(0, len(P), 512):
        d2 = ((P[i : i + 512, None, :] - P[None, :, :]) ** 2).sum(-1)
        best = max(best, float(d2.max()))
    return math.sqrt(best)
