import pytest

from tracker.config import ConfigError, load_config, load_preset, preset_names


def test_all_presets_load():
    names = preset_names()
    assert {"const-pose-recall", "const-pose-precision", "const-velocity-recall", "const-velocity-precision",
            "short-horizon", "passthrough"} <= set(names)
    for n in names:
        assert load_preset(n).name == n
    assert load_preset("short-horizon").graph.horizon == 3


def test_unknown_key_names_key_and_file(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("motion:\n  modle: constant_pose\n")
    with pytest.raises(ConfigError, match=r"c\.yaml.*motion\.modle"):
        load_config(p, "const-pose-recall")


def test_bad_values_are_rejected(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("motion:\n  model: brownian\n")
    with pytest.raises(ConfigError, match="motion.model"):
        load_config(p)
    p.write_text("output:\n  tau_t: fast\n")
    with pytest.raises(ConfigError, match="output.tau_t"):
        load_config(p)
    with pytest.raises(ConfigError, match="unknown preset"):
        load_preset("nope")


def test_user_config_overrides_preset(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("graph: {horizon: 10}\n")
    cfg = load_config(p, "const-velocity-recall")
    assert cfg.graph.horizon == 10 and cfg.motion.model == "constant_velocity"
