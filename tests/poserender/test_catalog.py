"""The HOPE catalog: the 28 objects in BOP order, their sizes and rest rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from poserender import catalog
from poserender.catalog import HOPE_OBJECTS, by_id, by_name

EXPECTED_NAMES = [
    "AlphabetSoup",
    "BBQSauce",
    "Butter",
    "Cherries",
    "ChocolatePudding",
    "Cookies",
    "Corn",
    "CreamCheese",
    "GranolaBars",
    "GreenBeans",
    "Ketchup",
    "MacaroniAndCheese",
    "Mayo",
    "Milk",
    "Mushrooms",
    "Mustard",
    "OrangeJuice",
    "Parmesan",
    "Peaches",
    "PeasAndCarrots",
    "Pineapple",
    "Popcorn",
    "Raisins",
    "SaladDressing",
    "Spaghetti",
    "TomatoSauce",
    "Tuna",
    "Yogurt",
]


def test_catalog_has_the_28_hope_objects_in_bop_order() -> None:
    assert [o.obj_id for o in HOPE_OBJECTS] == list(range(1, 29))
    assert [o.name for o in HOPE_OBJECTS] == EXPECTED_NAMES
    assert {o.kind for o in HOPE_OBJECTS} == set(catalog.KINDS)
    assert by_name("ketchup").obj_id == 11 and by_name(" TUNA ").obj_id == 27
    assert by_id(25).name == "Spaghetti"
    with pytest.raises(ValueError, match="1..28"):
        by_id(29)
    with pytest.raises(ValueError, match="unknown HOPE object"):
        by_name("Nutella")


def test_catalog_sizes_follow_the_dope_axis_order_per_kind() -> None:
    assert by_name("Cookies").size_mm == (167.2, 40.2, 122.7)  # box: width, depth, height
    assert by_name("Spaghetti").size_mm[2] == 249.9
    assert by_name("Tuna").size_mm == (70.8, 70.8, 32.6)  # can: height first in DOPE
    assert by_name("Ketchup").size_mm == (64.5, 43.4, 148.6)  # bottle: tall, flattened
    assert by_name("Milk").size_mm[2] == 190.4 and by_name("Parmesan").size_mm[2] == 102.9
    assert by_name("Yogurt").size_mm[2] == 53.7


def test_rest_rotations_are_rotations_with_one_per_stable_face() -> None:
    for obj in HOPE_OBJECTS:
        rots = obj.rest_rotations()
        assert np.allclose(rots[0], np.eye(3))
        for R in rots:
            assert np.allclose(R @ R.T, np.eye(3)) and math.isclose(np.linalg.det(R), 1.0)
        expected = {"box": 3, "can": 2, "bottle": 2}.get(obj.kind, 1)
        assert len(rots) == expected, obj.name
    R_back = by_name("Butter").rest_rotations()[2]  # lying on the back: the front (-y) face looks up
    assert np.allclose(R_back @ [0, -1, 0], [0, 0, 1])
