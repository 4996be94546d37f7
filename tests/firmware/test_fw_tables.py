"""Table entries as the firmware 2026.08 source defines them (values read off its C files,
cited per line), and the version the drone reports."""

import pytest

from cfrl.firmware.catalog import log_entries, param_specs
from cfrl.firmware.version import FIRMWARE_RELEASE

PARAMS = {s.entry.full_name: s for s in param_specs({})}
LOGS = {e.full_name for e in log_entries()}


@pytest.mark.parametrize("name, default", [
    ("health.propTestThreshold", 0.0),    # platform_defaults.h HEALTH_PROPELLER_TEST_THRESHOLD
    ("health.propTestThresholdL", 0.01),  # HEALTH_PROPELLER_TEST_THRESHOLD_LOW
    ("health.batTestPWMRatio", 0),        # Kconfig MOTORS_DEFAULT_BAT_TEST_PWM_RATIO
    ("posEstAlt.estAlphaAsl", 0.90),      # position_estimator_altitude.c
    ("posEstAlt.velFactor", 1.0),
    ("lighthouse.sweepStd2", 0.001),      # lighthouse_position_est.c sweepStdLh2
])
def test_defaults_are_the_firmwares(name: str, default: float) -> None:
    assert PARAMS[name].default == pytest.approx(default)


def test_deck_flags_of_a_default_build() -> None:
    # every deck driver Kconfig enables by default registers deck.<name> (u8, read-only)
    for n in ("bcFlow", "bcFlow2", "bcLoco", "bcDWM1000", "bcLighthouse4", "bcZRanger2",
              "bcMultiranger", "bcLedRing", "bcUSD", "bcAI", "bcBuzzer", "bcActiveMarker",
              "bcOA", "bcColorLedBot", "bcColorLedTop", "bcCam", "bcCamLink", "bcZRanger"):
        s = PARAMS[f"deck.{n}"]
        assert s.readonly and s.entry.ctype.name == "uint8_t" and s.default == 0
    # DECK_ZRANGER (v1, discontinued) defaults to n but DECK_FLOW selects it: a default build
    # has deck.bcZRanger, and cfclient's flight tab reads it


def test_logs_a_real_build_has() -> None:
    want = {"ctrlMel.zdx", "ctrlMel.zdy", "ctrlMel.zdz", "stabilizer.rtStab",
            "kalman.rtUpdate", "kalman.rtPred", "kalman.rtFinal", "health.motorPass",
            "health.batterySag", "health.batteryPass", "health.motorTestCount"}
    want |= {f"health.motorVar{a}M{m}" for a in "XY" for m in range(1, 5)}
    want |= {f"{g}.{a}_out{t}" for g in ("pid_attitude", "pid_rate")
             for a in ("roll", "pitch", "yaw") for t in ("P", "I", "D", "FF")}
    assert len(want) == 43 and want <= LOGS
    assert "pm.temp" not in LOGS  # only with PM_SYSTLINK_INCLUDE_TEMP


def test_version_is_the_mirrored_release() -> None:
    from cfrl.firmware.firmware import FIRMWARE_VERSION

    assert FIRMWARE_RELEASE == "2026.08" and FIRMWARE_VERSION == FIRMWARE_RELEASE


def test_pid_parameters_are_served_as_the_pid_module_has_them() -> None:
    """The PID's parameters (defaults and C types) come from its module, not a second copy:
    each is served with the PID port's default and firmware type (pid.h / TOC types, which
    tests/control/test_pid.py holds against the firmware's C)."""
    from cfrl.control.pid import PidController

    ctype = {"float": "float", "uint16": "uint16_t", "int8": "int8_t"}
    ctrl = PidController()
    for name, value in ctrl.params().items():
        spec = PARAMS[name]
        assert spec.default == spec.entry.ctype.convert(value), name  # as the C type holds it
        assert spec.entry.ctype.name == ctype[ctrl.param_types()[name]], name
