"""The one config base (posecore.config) on the real config models: strict scalars, merge semantics,
re-validation on replace, and one-line messages that name the key."""

import dataclasses

import pytest
from pydantic import ValidationError

from posecore.config import merge, validate
from posecore.errors import ConfigError, UserError
from synth.config import DatasetConfig, DmpConfig
from tracker.config import TrackerConfig, load_config, load_preset


@pytest.mark.parametrize("value, problem", [
    ("30", "scene.fps: expected a number, got '30'"),
    (True, "scene.fps: expected a number, got True"),
    (float("nan"), "scene.fps: nan is not a finite number"),
    (0.0, "scene.fps: 0.0 is out of range [0.1, 1000.0]"),
])
def test_a_number_must_be_a_finite_number_in_range(value, problem):
    with pytest.raises(ConfigError) as exc:
        validate(DatasetConfig, {"scene": {"fps": value}}, "x.yaml")
    assert str(exc.value) == f"x.yaml: {problem}"


def test_an_integer_is_a_valid_float_but_not_the_other_way_round():
    cfg = validate(DatasetConfig, {"scene": {"fps": 25}})
    assert cfg.scene.fps == 25.0 and isinstance(cfg.scene.fps, float)
    with pytest.raises(ConfigError, match=r"scene\.frames: expected an integer, got 2\.5"):
        validate(DatasetConfig, {"scene": {"frames": 2.5}})


@pytest.mark.parametrize("data, problem", [
    ({"scene": {"objects": {"count": [3]}}}, "scene.objects.count: expected 2 values, got 1"),
    ({"scene": {"objects": {"ids": [1, 3.5]}}}, "scene.objects.ids: [1, 3.5] fits none of the allowed forms"),
    ({"scene": {"objects": {"motion": "walk"}}}, "scene.objects.motion: 'walk' is not one of 'static', 'dmp'"),
    ({"scene": {"blur": 3}}, "scene.blur: expected a mapping, got 3"),
    ({"scene": {"objects": {"meshes": [{"obj_id": 3}]}}}, "scene.objects.meshes[0].path: required"),
    ({"scene": {"objects": {"count": [5, 2]}}}, "scene.objects.count: min 5 exceeds max 2"),
])
def test_messages_name_the_key_path(data, problem):
    with pytest.raises(ConfigError) as exc:
        validate(DatasetConfig, data, "x.yaml")
    message = str(exc.value)
    assert message.startswith(f"x.yaml: {problem}") and "\n" not in message


def test_merge_keeps_the_base_values_of_keys_the_mapping_lacks():
    base = load_preset("const-velocity-recall")
    merged = merge(base, {"graph": {"horizon": 10}}, "c.yaml")
    assert merged.graph.horizon == 10 and merged.graph.marginalize == base.graph.marginalize
    assert merged.motion == base.motion and merged.name == base.name
    with pytest.raises(ConfigError, match=r"c\.yaml: graph\.horizon: 0 must be >= 1"):
        merge(base, {"graph": {"horizon": 0}}, "c.yaml")


def test_configs_are_frozen_and_replace_validates_again():
    cfg = DmpConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.alpha = 1.0
    assert dataclasses.replace(cfg, alpha=30.0).alpha == 30.0
    with pytest.raises(ValidationError):
        dataclasses.replace(cfg, alpha=-1.0)
    with pytest.raises(ValidationError):
        TrackerConfig(method="kalman")


def test_the_tracker_loader_refuses_duplicate_keys_and_names_syntax_error_lines(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("graph:\n  horizon: 5\n  horizon: 6\n")
    with pytest.raises(ConfigError, match=r"t\.yaml:3: duplicate key 'horizon' \(first at line 2\)"):
        load_config(p)
    p.write_text("graph: {horizon: 5\n")
    with pytest.raises(UserError, match=r"t\.yaml:2:1: not valid YAML"):
        load_config(p)


def test_tracker_overrides_go_over_the_file_and_the_preset(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("graph: {horizon: 5}\noutput: {tau_t: 1.0e-5}\n")
    cfg = load_config(p, "const-pose-recall", ["graph.horizon=7"])
    assert cfg.graph.horizon == 7 and cfg.output.tau_t == 1.0e-5 and cfg.name == "const-pose-recall"
    with pytest.raises(ConfigError, match=r"t\.yaml: motion\.model: 'brownian' is not one of 'constant_pose'"):
        load_config(p, overrides=["motion.model=brownian"])
