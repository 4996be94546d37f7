"""A hover policy flies only the airframe and gain set it was trained on, unless forced; a
twin preflight flies it on a model first (issue 24)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cfrl.cli.main import run
from cfrl.errors import ConfigError
from cfrl.services.hover_pairing import check_pairing, flown_model, pairing

RADIO = "radio://0/80/2M/E7E7E7E7E7"
FWCAL = "nanobench-cf21-fwcal"


def test_the_pairing_is_read_from_the_manifest_and_checked() -> None:
    m = {"sim_model": {"name": FWCAL}, "gains": {"id": "gains/v5", "sha256": "ab" * 32,
                                                 "version_id": "sha256:" + "cd" * 32}}
    p = pairing(m)
    assert (p.model, p.gains_id, p.gains_spec) == (FWCAL, "gains/v5", "sha256:" + "cd" * 32)
    assert pairing({}).model == "cf2x" and pairing({}).gains_spec is None
    assert flown_model("sim://?deck=flow", None) == "cf2x"
    assert flown_model(f"sim://?model={FWCAL}", None) == FWCAL
    assert flown_model(RADIO, None) is None and flown_model(RADIO, FWCAL) == FWCAL
    assert check_pairing("v9", p, FWCAL, "ab" * 32, False) == []
    with pytest.raises(ConfigError, match="trained and verified on the nanobench-cf21-fwcal airframe"):
        check_pairing("v9", p, "cf2x", None, False)
    with pytest.raises(ConfigError, match="trained on gain set gains/v5"):
        check_pairing("v9", p, FWCAL, "ef" * 32, False)
    (w,) = check_pairing("v9", p, "cf2x", None, True)
    assert "--force" in w
    (w,) = check_pairing("v9", p, None, None, False)
    assert "not known" in w


@pytest.mark.timeout(60)
def test_a_cf2x_policy_on_the_calibrated_cf21_is_refused_before_flight(shipped: Path,
                                                                       capsys: pytest.CaptureFixture) -> None:
    code = run(["hover", "--policy", "v1", "--uri", f"sim://?deck=lighthouse&model={FWCAL}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "cf2x airframe" in err[0] and FWCAL in err[0] and "--force" in err[0]


@pytest.mark.timeout(240)
def test_the_twin_preflight_refuses_a_policy_that_misses_on_the_model(shipped: Path,
                                                                      capsys: pytest.CaptureFixture) -> None:
    # v1 (CF2X) declared on a CF2X radio drone, checked on the calibrated CF2.1 first: there it
    # never leaves the floor, so the flight is refused (5) before any link opens (that would be 4)
    code = run(["hover", "--policy", "v1", "--uri", RADIO, "--model", "cf2x", "--check-model", FWCAL,
                "--duration", "2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 5 and len(err) == 1
    assert "twin preflight" in err[0] and FWCAL in err[0] and "cm from the target" in err[0]
    # on its own airframe the twin passes, and the flight goes on to the (absent) radio
    # (in 15 s, the default flight: from the floor v1 needs about 10 s to arrive)
    code = run(["hover", "--policy", "v1", "--uri", RADIO, "--model", "cf2x", "--check-model", "cf2x",
                "--duration", "15"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 4, err


@pytest.mark.timeout(240)
def test_the_twin_preflight_flies_as_long_as_the_flight(shipped: Path) -> None:
    # a closed-loop action lasts until the drone arrives or its step timeout (1 s): the twin
    # flies the flight's duration of simulated time, not duration x 50 actions (on a drone that
    # never lifts, 50 times the flight)
    import numpy as np

    from cfrl.errors import PreflightError
    from cfrl.rl.hover.policy import load_policy
    from cfrl.services.hover_pairing import twin_preflight

    pol = load_policy("v1", shipped)
    goal = np.array(pol.env.target)
    out = twin_preflight(pol, "cf2x", goal, 15.0, 0.05, None)
    assert 15.0 <= out["flown_s"] < 15.0 + pol.env.step_timeout_s + 1e-9, out
    with pytest.raises(PreflightError, match="cm from the target"):
        twin_preflight(pol, FWCAL, goal, 2.0, 0.05, None)
