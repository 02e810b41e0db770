"""Small rotation / pose helpers for the motion modules (pure numpy).

Conventions (docs/conventions.md): quaternions are w-first ``[w, x, y, z]`` and unit; rotation vectors are
``angle * axis`` (rad); tangent vectors of SE(3) are ``[omega; v]`` (rotation first, GTSAM order); poses are 4x4
``T_ab``. Quaternion products ``quat_mul(a, b)`` compose like rotation matrices: ``R(a b) = R(a) R(b)``.

The DMP literature (Ude et al. 2014) writes the quaternion logarithm as the *half* rotation vector,
``log(q) = arccos(w) u / |u|``; :func:`quat_log` / :func:`quat_exp` follow that, and
:func:`quat_to_rotvec` / :func:`quat_from_rotvec` are the full-angle versions (``2 log``).
All functions accept a leading batch dimension unless stated otherwise.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def skew(w: np.ndarray) -> np.ndarray:
    """3x3 cross-product matrix of ``w`` (3,): ``skew(w) @ x == cross(w, x)``."""
    x, y, z = w
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of w-first quaternions (..., 4)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (= inverse for unit quaternions) of w-first quaternions (..., 4)."""
    q = np.asarray(q, float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) (..., 4)."""
    q = np.asarray(q, float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_exp(v: np.ndarray) -> np.ndarray:
    """Exponential of the pure quaternion ``[0, v]`` (half rotation vector, (..., 3)) -> unit quaternion (..., 4)."""
    v = np.asarray(v, float)
    th = np.linalg.norm(v, axis=-1, keepdims=True)
    # sin(th)/th, with its Taylor series near 0
    sinc = np.where(th > 1e-8, np.sin(th) / np.maximum(th, _EPS), 1.0 - th**2 / 6.0)
    return np.concatenate([np.cos(th), sinc * v], axis=-1)


def quat_log(q: np.ndarray) -> np.ndarray:
    """Logarithm of a unit quaternion: ``arccos(w) u / |u|`` (half rotation vector, (..., 3)).

    No hemisphere flip: for ``w < 0`` the result has norm > pi/2 (a rotation of more than pi, the long way). Callers
    that want the short way choose the sign first (see :func:`quat_shortest`)."""
    q = np.asarray(q, float)
    w = np.clip(q[..., :1], -1.0, 1.0)
    u = q[..., 1:]
    n = np.linalg.norm(u, axis=-1, keepdims=True)
    th = np.arctan2(n, w)  # = arccos(w) for unit q, accurate near 0
    scale = np.where(n > 1e-12, th / np.maximum(n, _EPS), 1.0)
    return scale * u


def quat_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (..., 4) of the rotation vector ``r`` (..., 3) (rad)."""
    return quat_exp(0.5 * np.asarray(r, float))


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3) of the unit quaternion ``q``, sign as given (no short-way flip)."""
    return 2.0 * quat_log(q)


def quat_shortest(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``q`` or ``-q`` (same rotation), whichever lies in the hemisphere of ``ref`` (dot product >= 0)."""
    q = np.asarray(q, float)
    s = np.where(np.sum(q * np.asarray(ref, float), axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    return q * s


def make_continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs along a quaternion sequence (n, 4) so consecutive quaternions have dot product >= 0."""
    q = np.array(q, float)
    for k in range(1, len(q)):
        if q[k] @ q[k - 1] < 0.0:
            q[k] = -q[k]
    return q


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of w-first quaternions (..., 4) (normalised first)."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    R = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                  2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                  2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    return R.reshape(*R.shape[:-1], 3, 3)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """w-first unit quaternion(s) (..., 4) of rotation matrices (..., 3, 3), with ``w >= 0`` (Shepperd's method)."""
    R = np.asarray(R, float)
    flat = R.reshape(-1, 3, 3)
    out = np.empty((len(flat), 4))
    for k, M in enumerate(flat):
        tr = M[0, 0] + M[1, 1] + M[2, 2]
        i = int(np.argmax([tr, M[0, 0], M[1, 1], M[2, 2]]))
        if i == 0:
            s = 2.0 * np.sqrt(1.0 + tr)
            q = [0.25 * s, (M[2, 1] - M[1, 2]) / s, (M[0, 2] - M[2, 0]) / s, (M[1, 0] - M[0, 1]) / s]
        elif i == 1:
            s = 2.0 * np.sqrt(1.0 + M[0, 0] - M[1, 1] - M[2, 2])
            q = [(M[2, 1] - M[1, 2]) / s, 0.25 * s, (M[0, 1] + M[1, 0]) / s, (M[0, 2] + M[2, 0]) / s]
        elif i == 2:
            s = 2.0 * np.sqrt(1.0 + M[1, 1] - M[0, 0] - M[2, 2])
            q = [(M[0, 2] - M[2, 0]) / s, (M[0, 1] + M[1, 0]) / s, 0.25 * s, (M[1, 2] + M[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + M[2, 2] - M[0, 0] - M[1, 1])
            q = [(M[1, 0] - M[0, 1]) / s, (M[0, 2] + M[2, 0]) / s, (M[1, 2] + M[2, 1]) / s, 0.25 * s]
        q = np.asarray(q)
        out[k] = q if q[0] >= 0 else -q
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return out.reshape(*R.shape[:-2], 4)


def pose_from_pq(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """4x4 poses (..., 4, 4) from translations ``p`` (..., 3) and w-first quaternions ``q`` (..., 4)."""
    p = np.asarray(p, float)
    R = quat_to_matrix(q)
    T = np.zeros((*p.shape[:-1], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def pq_from_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p, q)``: translations (..., 3) and w-first quaternions (..., 4, ``w >= 0``) of 4x4 poses (..., 4, 4)."""
    T = np.asarray(T, float)
    return T[..., :3, 3].copy(), matrix_to_quat(T[..., :3, :3])


def so3_exp(r: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of the rotation vector ``r`` (3,) (Rodrigues)."""
    r = np.asarray(r, float)
    th = float(np.linalg.norm(r))
    K = skew(r)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + (np.sin(th) / th) * K + ((1.0 - np.cos(th)) / th**2) * K @ K


def so3_left_jacobian(r: np.ndarray) -> np.ndarray:
    """Left Jacobian ``J_l(r)`` of SO(3): ``Exp(r + d) ~= Exp(J_l(r) d) Exp(r)``; the spatial (world-frame)
    angular velocity of ``Exp(r(t))`` is ``J_l(r) r'``."""
    r = np.asarray(r, float)
    th = float(np.linalg.norm(r))
    K = skew(r)
    if th < 1e-6:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return np.eye(3) + ((1.0 - np.cos(th)) / th**2) * K + ((th - np.sin(th)) / th**3) * K @ K


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """4x4 ``Exp(xi)`` of the twist ``xi = [omega; v]`` (rad, m); equals ``gtsam.Pose3.Expmap(xi).matrix()``."""
    xi = np.asarray(xi, float)
    w, v = xi[:3], xi[3:]
    T = np.eye(4)
    T[:3, :3] = so3_exp(w)
    T[:3, 3] = so3_left_jacobian(w) @ v
    return T


def se3_log(T: np.ndarray) -> np.ndarray:
    """Twist ``[omega; v]`` (6,) with ``se3_exp(se3_log(T)) == T`` (rotation angle < pi)."""
    T = np.asarray(T, float)
    w = quat_to_rotvec(matrix_to_quat(T[:3, :3]))
    return np.concatenate([w, np.linalg.solve(so3_left_jacobian(w), T[:3, 3])])


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle (rad) of rotation matrices (..., 3, 3)."""
    R = np.asarray(R, float)
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    """A uniformly distributed unit quaternion (w-first, ``w >= 0``) drawn from ``rng``."""
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q
