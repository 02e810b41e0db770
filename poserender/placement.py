"""Placing objects on the table: resting on z = 0 on natural faces, random yaw, no interpenetration
(:func:`place_on_table`, the generator's static scenes), or at a free spot a given distance from the others
(:func:`free_spot`, the closed loop's distractors). Both raise :class:`PlacementError` when they cannot."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from posecore.errors import UserError
from poserender.library import ObjectModel


class PlacementError(UserError):
    """No placement satisfies the constraints (too many or too large objects for the space given)."""


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _obb(vertices_w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """2D oriented box around xy of the vertices using their principal axes: (centre, axes (2,2), half)."""
    xy = vertices_w[:, :2]
    c = 0.5 * (xy.min(0) + xy.max(0))
    cov = np.cov((xy - xy.mean(0)).T)
    _, vecs = np.linalg.eigh(cov)
    proj = (xy - c) @ vecs
    lo, hi = proj.min(0), proj.max(0)
    centre = c + vecs @ (0.5 * (lo + hi))
    return centre, vecs, 0.5 * (hi - lo)


def obb_overlap(a: tuple, b: tuple, gap: float = 0.0) -> bool:
    """Separating-axis test between two 2D oriented boxes (centre, axes, half extents) inflated by gap/2."""
    ca, Aa, ha = a
    cb, Ab, hb = b
    d = cb - ca
    for axis in (*Aa.T, *Ab.T):
        ra = np.sum(np.abs(Aa.T @ axis) * (ha + gap / 2))
        rb = np.sum(np.abs(Ab.T @ axis) * (hb + gap / 2))
        if abs(d @ axis) > ra + rb:
            return False
    return True


def rest_rotations(model: ObjectModel) -> list[np.ndarray]:
    """Natural resting orientations ``R_wo``: the catalog's for HOPE stand-ins, upright otherwise."""
    try:
        from poserender.catalog import by_id

        entry = by_id(model.obj_id)
        if entry.name.lower() == model.name.lower():
            return [np.asarray(R, float) for R in entry.rest_rotations()]
    except (KeyError, ValueError, ImportError, AttributeError):
        pass
    return [np.eye(3)]


def place_on_table(models: Sequence[ObjectModel], rng: np.random.Generator, spacing: float, gap: float,
                   max_tries: int = 2000) -> list[np.ndarray]:
    """``T_wo`` per object: resting on z = 0 inside a square of side ``len(models) x spacing`` centred at the
    origin (grown by 10 % whenever an object does not fit after many draws), footprints ``gap`` apart."""
    side = max(len(models) * spacing, 0.05)
    poses: list[np.ndarray] = []
    boxes: list[tuple] = []
    order = sorted(range(len(models)), key=lambda i: -models[i].diameter)  # big ones first
    placed: dict[int, np.ndarray] = {}
    for i in order:
        model = models[i]
        rests = rest_rotations(model)
        for attempt in range(max_tries * 10):
            if attempt and attempt % max_tries == 0:
                side *= 1.1
            R = _rot_z(rng.uniform(-np.pi, np.pi)) @ rests[rng.integers(len(rests))]
            v = model.vertices @ R.T
            half = side / 2
            xy = rng.uniform(-half, half, size=2)
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = [xy[0], xy[1], -v[:, 2].min()]
            box = _obb(v + T[:3, 3])
            if not any(obb_overlap(box, other, gap) for other in boxes):
                boxes.append(box)
                placed[i] = T
                break
        else:  # pragma: no cover - the square grows without bound, so this needs absurd inputs
            raise PlacementError(f"could not place object {model.name} without overlap in {max_tries * 10} draws")
    poses = [placed[i] for i in range(len(models))]
    return poses


def free_spot(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, taken: Sequence[np.ndarray],
              min_dist: float, tries: int = 200) -> np.ndarray:
    """A point drawn uniformly in the box ``[lo, hi)`` more than ``min_dist`` from every point of ``taken``
    (rejection sampling, at most ``tries`` draws); PlacementError when none of the draws is free."""
    for _ in range(tries):
        xy = rng.uniform(lo, hi)
        if all(np.linalg.norm(xy - p) > min_dist for p in taken):
            return xy
    raise PlacementError(f"no point of [{', '.join(f'{v:g}' for v in lo)}] x [{', '.join(f'{v:g}' for v in hi)}] "
                         f"is {min_dist:g} m from the {len(taken)} placed ones in {tries} draws")
