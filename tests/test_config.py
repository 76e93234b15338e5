"""The typed, versioned configuration: the shipped file loads; mistakes are one-line errors."""

from __future__ import annotations

import pytest

from imumocap import config
from imumocap.errors import ConfigError


def write(tmp_path, text):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


def test_shipped_config_loads_and_equals_defaults():
    assert config.load() == config.Config()


def test_pelvis_is_channel_13():
    assert config.load().channels["pelvis"] == 13


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "schema_version: 1\nsolver:\n  planted_epsilon_m: -1\n",
            r"solver\.planted_epsilon_m: expected a value in \[0.0, 0.1\] m",
        ),
        ("schema_version: 1\nsolverx: 1\n", "solverx: unknown key"),
        ("schema_version: 1\ngame: {straight_dot: a}\n", "game.straight_dot: expected a number"),
        ("schema_version: 1\nrender: {vsync: 3}\n", "render.vsync: expected true or false"),
        ("schema_version: 1\nrender: {camera: top}\n", "render.camera: expected one of"),
        ("schema_version: 2\n", "schema_version: this release reads version 1"),
        ("body: {height_m: 1.8}\n", "schema_version: missing"),
        ("schema_version: 1\nchannels: {pelvis: 13}\n", "no channel for bone"),
        ("schema_version: [1\n", "not valid YAML"),
        ("- 1\n", "expected a mapping at the top level"),
    ],
)
def test_mistakes_name_file_key_and_expectation(tmp_path, text, message):
    p = write(tmp_path, text)
    with pytest.raises(ConfigError, match=message) as info:
        config.load(p)
    assert str(p) in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such configuration file"):
        config.load(tmp_path / "nope.yaml")


def test_save_then_load_round_trips(tmp_path):
    cfg = config.from_mapping(config.Config, {"schema_version": 1, "body": {"height_m": 1.62}})
    out = tmp_path / "saved.yaml"
    config.save(cfg, out)
    assert config.load(out) == cfg
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_shipped_accurate_profile_loads_with_bow_and_rocker():
    cfg = config.load(config.default_config_path().with_name("accurate.yaml"))
    assert cfg.calibration.use_bow
    assert cfg.solver.contact == "rocker"
    # everything else as the shipped defaults
    assert cfg.channels == config.Config().channels
