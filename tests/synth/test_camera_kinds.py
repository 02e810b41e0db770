"""The camera trajectory kinds: one module each, found through one registry that the config's choices come from."""

import typing

import pytest

from synth.config import CameraPathConfig, load_config
from synth.motion.cameras import KINDS, camera_kind


def test_the_config_offers_exactly_the_registered_kinds():
    assert typing.get_args(typing.get_type_hints(CameraPathConfig)["kind"]) == tuple(KINDS) == \
        ("hemisphere", "robot", "file")
    for name in KINDS:
        module = camera_kind(name)
        assert callable(module.motion) and callable(module.depth_reach), name


def test_an_unknown_kind_is_refused_naming_the_registered_ones():
    with pytest.raises(ValueError, match="orbit.*hemisphere, robot, file"):
        camera_kind("orbit")
    with pytest.raises(ValueError, match="kind: 'orbit' is not one of 'hemisphere', 'robot', 'file'"):
        load_config(None, ["scene.camera.trajectory.kind=orbit"])
