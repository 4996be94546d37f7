"""The fleet file: crazyswarm2's crazyflies.yaml as it is, cfrl's form, one line per bad entry."""

from __future__ import annotations

from pathlib import Path

import pytest

from cfrl.errors import ConfigError
from cfrl.fleet.fleetfile import load_fleet

# crazyswarm2's own example layout (crazyflie/config/crazyflies.yaml): robots by name, each
# with enabled, uri, initial_position and a type under robot_types; other sections ignored
CRAZYSWARM2 = """\
robots:
  cf231:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E7E7
    initial_position: [0.0, 0.0, 0.0]
    type: cf21
  cf5:
    enabled: false
    uri: radio://0/80/2M/E7E7E7E705
    initial_position: [-0.5, -0.5, 0.0]
    type: cf21
robot_types:
  cf21:
    motion_capture:
      enabled: true
      marker: default_single_marker
    big_quad: false
    battery:
      voltage_warning: 3.8
      voltage_critical: 3.7
all:
  firmware_logging:
    enabled: false
"""


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "crazyflies.yaml"
    p.write_text(text)
    return p


def test_crazyswarm2s_file_reads_as_it_is(tmp_path: Path) -> None:
    f = load_fleet(_write(tmp_path, CRAZYSWARM2))
    assert f.form == "crazyswarm2" and [d.name for d in f.drones] == ["cf231", "cf5"]
    assert [d.name for d in f.enabled] == ["cf231"]
    d = f.drones[1]
    assert (d.uri, d.initial_position, d.type, d.enabled) == ("radio://0/80/2M/E7E7E7E705", (-0.5, -0.5, 0.0),
                                                              "cf21", False)


def test_cfrls_form_defaults_enabled_and_the_origin(tmp_path: Path) -> None:
    f = load_fleet(_write(tmp_path, "drones:\n  - {name: a, uri: 'sim://?seed=1'}\n"
                                    "  - {name: b, uri: 'sim://?seed=2', initial_position: [1, 0, 0]}\n"))
    assert f.form == "cfrl" and [(d.name, d.enabled, d.initial_position) for d in f.drones] == [
        ("a", True, (0.0, 0.0, 0.0)), ("b", True, (1.0, 0.0, 0.0))]


@pytest.mark.parametrize(("text", "words"), [
    ("robots: {}\n", "robots: must map"),
    ("nothing: 1\n", "not a fleet file"),
    ("robots:\n  cf1: {uri: 'radio://0/80/2M/E7E7E7E701', enabled: maybe}\n", "'cf1': enabled"),
    ("robots:\n  cf1: {enabled: true}\n", "'cf1' has no uri"),
    ("robots:\n  cf1: {uri: 'carrier-pigeon://1'}\n", "'cf1'"),
    ("robots:\n  cf1: {uri: 'sim://', initial_position: [0, 0]}\n", "'cf1': initial_position"),
    ("robots:\n  cf1: {uri: 'sim://', initial_position: [0, .nan, 0]}\n", "'cf1': initial_position"),
    ("robots:\n  cf1: {uri: 'sim://', type: cf3}\nrobot_types: {cf21: {}}\n", "type 'cf3'"),
    ("robots:\n  a: {uri: 'sim://?seed=1'}\n  b: {uri: 'sim://?seed=1'}\n", "same uri"),
    ("robots:\n  a: {uri: 'sim://', enabled: false}\n", "no drone is enabled"),
    ("drones:\n  - {uri: 'sim://'}\n", "needs a name"),
    ("robots:\n  a: {uri: 'sim://'}\n  a: {uri: 'sim://?seed=2'}\n", "a"),
])
def test_a_bad_fleet_file_is_one_line_naming_the_entry(tmp_path: Path, text: str, words: str) -> None:
    with pytest.raises(ConfigError) as exc:
        load_fleet(_write(tmp_path, text))
    msg = str(exc.value)
    assert "\n" not in msg and words in msg and str(tmp_path) in msg, msg
