import json

import pytest

from cfrl.control import gains as g
from cfrl.control.gains import gains_from_cfclient
from cfrl.errors import GainError


def test_firmware_defaults_match_the_firmware():
    d = g.FIRMWARE_DEFAULTS
    assert (d.kp_xy, d.kd_xy, d.ki_xy, d.i_range_xy) == (0.4, 0.2, 0.05, 2.0)
    assert (d.kp_z, d.kd_z, d.ki_z, d.i_range_z) == (1.25, 0.4, 0.05, 0.4)
    assert (d.kR_xy, d.kw_xy, d.ki_m_xy, d.i_range_m_xy) == (70000, 20000, 0.0, 1.0)
    assert (d.kR_z, d.kw_z, d.ki_m_z, d.i_range_m_z) == (60000, 12000, 500, 1500)
    assert (d.kd_omega_rp, d.mass, d.massThrust) == (200, 0.029, 132000)
    assert g.REPORT_DEFAULTS.kd_z == 0.5
    assert len(g.REPORT_GAIN_NAMES) == 12
    assert set(g.REPORT_GAIN_NAMES) <= set(g.GAIN_NAMES)


def test_params_use_firmware_names():
    p = g.FIRMWARE_DEFAULTS.to_params()
    assert p["ctrlMel.kp_xy"] == 0.4 and p["ctrlMel.massThrust"] == 132000
    assert len(p) == 19


@pytest.mark.parametrize(
    ("values", "fragment"),
    [
        ({"kp_foo": 1.0}, "unknown gain 'kp_foo'"),
        ({"ctrlMel.kp_xy": float("nan")}, "ctrlMel.kp_xy is nan; allowed range [0, 5]"),
        ({"kd_xy": -0.1}, "ctrlMel.kd_xy = -0.1 is out of bounds; allowed range [0, 5]"),
        ({"kR_xy": 7e6}, "ctrlMel.kR_xy = 7e+06 is out of bounds; allowed range [0, 500000]"),
        ({"kp_z": "fast"}, "ctrlMel.kp_z must be a number"),
    ],
)
def test_bad_gains_are_refused_naming_field_and_range(values, fragment):
    with pytest.raises(GainError) as exc:
        g.from_mapping(values)
    assert fragment in str(exc.value)


def test_load_file_json_and_nested(tmp_path):
    f = tmp_path / "set.json"
    f.write_text(json.dumps({"gains": {"ctrlMel.kp_xy": 0.5, "kd_z": 0.45}}))
    gs = g.load_file(f)
    assert gs.kp_xy == 0.5 and gs.kd_z == 0.45 and gs.kp_z == 1.25


def test_load_file_refuses_broken_json(tmp_path):
    f = tmp_path / "bad.json"
    f.write_text("{kp_xy: 1")
    with pytest.raises(GainError, match="not valid JSON"):
        g.load_file(f)


def test_resolve_named_and_unknown():
    assert g.resolve("report-tuned")[1] == g.REPORT_TUNED
    with pytest.raises(GainError, match="unknown gain set 'nope'"):
        g.resolve("nope")


def test_cfclient_yaml_round_trip(tmp_path):
    import yaml

    from cfrl.flight.cfclient_file import state, write_param_file

    base = g.FIRMWARE_DEFAULTS.to_params()
    f = tmp_path / "set.yaml"
    write_param_file(f, {n: state(True, base[n], v) for n, v in g.REPORT_TUNED.to_params().items()})
    doc = yaml.safe_load(f.read_text())  # what cflib's ParamFileManager wrote
    assert doc["type"] == "persistent_param_state" and doc["version"] == "1"
    entry = doc["params"]["ctrlMel.kR_xy"]
    assert entry == {"is_stored": True, "default_value": 70000.0, "stored_value": 64786.842}
    assert g.load_file(f) == g.REPORT_TUNED
    assert gains_from_cfclient(doc) == g.REPORT_TUNED
    del doc["params"]["ctrlMel.kR_xy"]["default_value"]
    with pytest.raises(GainError, match="lacks default_value"):
        gains_from_cfclient(doc)


def test_sha256_depends_on_values_only():
    a = g.FIRMWARE_DEFAULTS.sha256()
    assert a == g.MellingerGains().sha256()
    assert a != g.FIRMWARE_DEFAULTS.replace(kp_xy=0.41).sha256()
    # A second computation: the firmware's defaults as controller_mellinger.c initialises
    # g_self (CF_MASS 0.029 kg for a CF2.x), hashed by hand as the documented canonical form
    # (JSON of name → float, keys sorted).  The hover manifests record this same hash as the
    # gain set their policies were trained with.
    import hashlib

    firmware_c = {"mass": 0.029, "massThrust": 132000, "kp_xy": 0.4, "kd_xy": 0.2, "ki_xy": 0.05,
                  "i_range_xy": 2.0, "kp_z": 1.25, "kd_z": 0.4, "ki_z": 0.05, "i_range_z": 0.4,
                  "kR_xy": 70000, "kw_xy": 20000, "ki_m_xy": 0.0, "i_range_m_xy": 1.0, "kR_z": 60000,
                  "kw_z": 12000, "ki_m_z": 500, "i_range_m_z": 1500, "kd_omega_rp": 200}
    by_hand = hashlib.sha256(json.dumps({k: float(v) for k, v in firmware_c.items()},
                                        sort_keys=True).encode()).hexdigest()
    assert a == by_hand == "dc056e16a50d8f024555e7622edc9b10d9f0145f86b64bb4e7931104fd8e3f7f"
