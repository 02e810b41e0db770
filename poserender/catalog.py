"""The 28 HOPE grocery objects (BOP obj_ids 1..28, alphabetical) as the project's stand-ins describe them.

Sizes are the model-frame bounding box in metres, ``(size_x, size_y, size_z)``, with the origin at the box
centre and +Z up when the object stands naturally (BOP convention). They come from the DOPE cuboid extents
(design notes, section 5), whose axis order differs per kind and is converted here:

- ``box``: ``width x depth x height`` -> x = width, y = depth (the thinnest), z = height.
- ``can`` / ``short_can`` / ``shaker`` / ``cup``: ``height x d1 x d2``; round, so size_x = size_y =
  max(d1, d2) (the outer rim / lid diameter, so the box contains the whole object).
- ``bottle``: ``height x d1 x d2``; the bottles are flattened, x = the wider, y = the thinner number.
- ``carton``: ``height x d1 x d2``; x = d1 (the gable ridge runs along x), y = d2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

Kind = Literal["box", "can", "short_can", "bottle", "carton", "shaker", "cup"]
KINDS: tuple[str, ...] = ("box", "can", "short_can", "bottle", "carton", "shaker", "cup")
REVOLUTION_KINDS: frozenset[str] = frozenset({"can", "short_can", "bottle", "shaker", "cup"})


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    R = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return np.round(R, 15) + 0.0  # exact 0/1 entries for right angles, no -0.0


@dataclass(frozen=True)
class HopeObject:
    """One HOPE object: BOP id, name, shape kind, model-frame bbox size (m) and the DOPE extents (mm)."""

    obj_id: int
    name: str
    kind: str
    size: tuple[float, float, float]
    dope_extents_mm: tuple[float, float, float]

    @property
    def size_mm(self) -> tuple[float, float, float]:
        """Bounding-box size in millimetres (BOP ``size_x/y/z``)."""
        return tuple(round(s * 1000.0, 6) for s in self.size)  # type: ignore[return-value]

    @property
    def is_revolution(self) -> bool:
        """True for shapes built as solids of revolution (possibly with an elliptical section)."""
        return self.kind in REVOLUTION_KINDS

    def rest_rotations(self) -> list[np.ndarray]:
        """Stable natural resting orientations on a horizontal table, as 3x3 ``R_wo`` (world z up).

        - every object: upright (identity, model +Z up);
        - boxes (front face = model -y, back face = +y): also lying on the front, ``R_x(+90 deg)``
          (model +y up), and lying on the back, ``R_x(-90 deg)`` (model -y up, the front visible);
        - cans and bottles: also lying on the side, ``R_x(+90 deg)`` (model +y up, the axis horizontal along
          world -y; for the flattened bottles this puts a wide face down). Short cans (Tuna, Mushrooms) and
          cartons, shakers and cups rest upright only.

        Compose with a yaw about world z, ``R_z(yaw) @ R``, for variety; see ``rest_height``.
        """
        rots = [np.eye(3)]
        if self.kind == "box":
            rots += [_rot_x(math.pi / 2), _rot_x(-math.pi / 2)]
        elif self.kind in ("can", "bottle"):
            rots.append(_rot_x(math.pi / 2))
        return rots

    def rest_height(self, R_wo: np.ndarray) -> float:
        """Height (m) of the model origin above the table when resting with rotation ``R_wo``.

        Half the extent of the rotated bounding box along world z; exact for the rest rotations above.
        """
        R_wo = np.asarray(R_wo, dtype=np.float64)
        return float(0.5 * np.abs(R_wo[2]) @ np.asarray(self.size))


# name, kind, DOPE cuboid extents (mm), in BOP obj_id order (alphabetical).
_TABLE: tuple[tuple[str, str, tuple[float, float, float]], ...] = (
    ("AlphabetSoup", "can", (83.6, 71.1, 66.1)),
    ("BBQSauce", "bottle", (148.3, 43.5, 64.6)),
    ("Butter", "box", (52.8, 23.9, 103.3)),
    ("Cherries", "can", (58.0, 70.9, 66.1)),
    ("ChocolatePudding", "box", (49.5, 29.9, 83.5)),
    ("Cookies", "box", (167.2, 40.2, 122.7)),
    ("Corn", "can", (58.0, 70.9, 66.1)),
    ("CreamCheese", "box", (53.2, 24.2, 103.6)),
    ("GranolaBars", "box", (124.0, 38.7, 165.3)),
    ("GreenBeans", "can", (57.6, 70.6, 65.7)),
    ("Ketchup", "bottle", (148.6, 43.4, 64.5)),
    ("MacaroniAndCheese", "box", (166.3, 40.2, 123.5)),
    ("Mayo", "bottle", (147.9, 41.0, 64.5)),
    ("Milk", "carton", (190.4, 73.3, 72.2)),
    ("Mushrooms", "short_can", (33.3, 70.8, 65.9)),
    ("Mustard", "bottle", (160.0, 48.6, 65.1)),
    ("OrangeJuice", "carton", (192.5, 72.8, 71.6)),
    ("Parmesan", "shaker", (102.9, 66.1, 71.1)),
    ("Peaches", "can", (57.8, 71.0, 65.9)),
    ("PeasAndCarrots", "can", (58.5, 70.6, 65.9)),
    ("Pineapple", "can", (57.6, 69.6, 65.7)),
    ("Popcorn", "box", (85.0, 38.3, 126.5)),
    ("Raisins", "box", (123.2, 39.8, 85.9)),
    ("SaladDressing", "bottle", (147.4, 43.7, 64.0)),
    ("Spaghetti", "box", (49.8, 28.5, 249.9)),
    ("TomatoSauce", "can", (82.8, 70.2, 66.5)),
    ("Tuna", "short_can", (32.6, 70.8, 65.8)),
    ("Yogurt", "cup", (53.7, 68.0, 67.9)),
)


def _size_m(kind: str, ext: tuple[float, float, float]) -> tuple[float, float, float]:
    a, b, c = ext
    if kind == "box":
        mm = (a, b, c)
    elif kind in ("can", "short_can", "shaker", "cup"):
        mm = (max(b, c), max(b, c), a)
    elif kind == "bottle":
        mm = (max(b, c), min(b, c), a)
    elif kind == "carton":
        mm = (b, c, a)
    else:  # pragma: no cover - the table above only uses known kinds
        raise ValueError(f"unknown kind {kind!r}")
    return tuple(round(v / 1000.0, 9) for v in mm)  # type: ignore[return-value]


HOPE_OBJECTS: tuple[HopeObject, ...] = tuple(
    HopeObject(i + 1, name, kind, _size_m(kind, ext), ext) for i, (name, kind, ext) in enumerate(_TABLE)
)
_BY_NAME = {o.name.lower(): o for o in HOPE_OBJECTS}


def by_id(obj_id: int) -> HopeObject:
    """The HOPE object with BOP ``obj_id`` (1..28); ValueError otherwise."""
    if not isinstance(obj_id, (int, np.integer)) or not 1 <= int(obj_id) <= len(HOPE_OBJECTS):
        raise ValueError(f"HOPE obj_id must be an integer in 1..{len(HOPE_OBJECTS)}, got {obj_id!r}")
    return HOPE_OBJECTS[int(obj_id) - 1]


def by_name(name: str) -> HopeObject:
    """The HOPE object called ``name`` (case-insensitive, e.g. ``"ketchup"``); ValueError otherwise."""
    try:
        return _BY_NAME[str(name).strip().lower()]
    except KeyError:
        known = ", ".join(o.name for o in HOPE_OBJECTS)
        raise ValueError(f"unknown HOPE object {name!r}; known: {known}") from None
