"""The configs shipped inside the package: reachable by name, listed by `synth configs`, each loads."""

from __future__ import annotations

from pathlib import Path

import pytest

import synth
from synth.bundled import CONFIGS_DIR, config_description, config_names, resolve_config
from synth.cli import EXIT_BAD_INPUT, main
from synth.config import load_config


def test_bundled_configs_live_inside_the_synth_package():
    assert CONFIGS_DIR == Path(synth.__file__).parent / "configs"
    assert config_names() == ["custom_scene", "demo_dynamic", "demo_static", "synth_hope_dynamic",
                              "synth_hope_dynamic_noisy", "synth_hope_static", "synth_hope_static_noisy"]


@pytest.mark.parametrize("name", config_names())
def test_every_bundled_config_loads_by_name_and_describes_itself_in_one_line(name):
    path = resolve_config(name)
    assert path == CONFIGS_DIR / f"{name}.yaml"
    cfg = load_config(path)
    assert cfg.name
    for mesh in cfg.scene.objects.meshes:  # relative to the config file, so the bundled mesh is found
        assert mesh.path.is_file() and CONFIGS_DIR in mesh.path.parents
    description = config_description(name)
    assert len(description) > 20 and "\n" not in description


def test_the_paper_configs_by_name_are_the_paper_datasets():
    static = load_config(resolve_config("synth_hope_static"))
    dynamic = load_config(resolve_config("synth_hope_dynamic"))
    assert (static.name, static.scenes, static.scene.frames) == ("SynthHOPEStatic", 10, 351)
    assert (dynamic.name, dynamic.scenes, dynamic.scene.frames) == ("SynthHOPEDynamic", 10, 351)
    assert static.scene.objects.motion == "static" and dynamic.scene.objects.motion == "dmp"


def test_a_file_wins_over_a_bundled_name_and_a_missing_yaml_path_is_reported_as_missing(tmp_path, monkeypatch,
                                                                                           capsys):
    monkeypatch.chdir(tmp_path)
    Path("synth_hope_static").write_text("name: Mine\nscenes: 1\n")  # a file without suffix, named like one
    assert resolve_config("synth_hope_static") == Path("synth_hope_static")
    assert load_config(resolve_config("synth_hope_static")).name == "Mine"
    Path("mine.yaml").write_text("name: MineToo\n")
    assert load_config(resolve_config("mine.yaml")).name == "MineToo"
    assert main(["generate", "demo_static.yaml", "--out", "out"]) == EXIT_BAD_INPUT  # a path, not a name
    assert "demo_static.yaml: file is missing" in capsys.readouterr().err
    assert not Path("out").exists()


def test_an_unknown_name_exits_2_listing_the_bundled_configs_and_writes_nothing(tmp_path, capsys):
    assert main(["generate", "synth_hope_statik", "--out", str(tmp_path / "out")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip()
    assert err.startswith("synth: synth_hope_statik: neither a file nor a bundled config")
    assert "synth_hope_static" in err and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_synth_configs_lists_every_bundled_config_with_its_description(capsys):
    assert main(["configs"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == config_names()
    for line, name in zip(lines, config_names(), strict=True):
        assert line.endswith(config_description(name))
