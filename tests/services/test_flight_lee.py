"""A step flown on the firmware's Lee controller (``stabilizer.controller`` 5) against the
simulated Crazyflie through real cflib (``sim://``), in real time.

The flight job selects its controller in preflight; here that one step writes 5 instead of 2
through cflib's parameter write and checks the drone reads back 5 — the rest (preflight,
Kalman reset, arming, takeoff, the streamed step, landing) is the job as it flies any drone.

The Lee is written in SI units, so its yaw gains hold for the airframe they were tuned on:
the firmware's ``THRUST2TORQUE`` (0.00699 N·m of yaw per N of thrust, the CF2.1+ props)
maps a yaw torque to motor forces.  The simulated cf2x turns a thrust into ``km/kf`` =
0.0251 N·m/N of drag torque, 3.6 times that, and with the firmware's ``KR_z``/``Kw_z``/``KI_z``
its yaw loop (3.6 × the gain, past the 80 Hz gyro filter's phase) limit-cycles between the
motor limits.  So the selection also writes those three scaled by ``THRUST2TORQUE / (km/kf)``
(``ctrlLee.*`` through cflib, as a user retuning the Lee for their airframe would): the loop
the C's designer set, on this airframe.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import pytest

from cfrl.flight import paramio, preflight
from cfrl.flight.params import CONTROLLER_PARAM
from cfrl.services.fly import fly_step
from cfrl.telemetry import read_flight

LEE = 5


@pytest.fixture(scope="module")
def sim_env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    root = tmp_path_factory.mktemp("flight_lee")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CFRL_SIM_EEPROM", str(root / "eeprom.json"))
        mp.delenv("CFRL_URI", raising=False)
        mp.setenv("CFRL_CONFIG", str(root / "no-config.toml"))
        (root / "no-config.toml").write_text("")

        def select_lee(drone, report) -> None:  # noqa: ANN001 - preflight's own signature
            for name, value in yaw_gains_for_the_model().items():
                paramio.write(drone, f"ctrlLee.{name}", value)
            paramio.write(drone, CONTROLLER_PARAM, LEE)
            now = int(paramio.read(drone, CONTROLLER_PARAM))
            assert now == LEE, f"{CONTROLLER_PARAM} reads {now} after writing {LEE}"
            report.controller = "Lee"
            report.checks.append("Lee controller selected")

        mp.setattr(preflight, "select_controller", select_lee)
        yield root


def yaw_gains_for_the_model() -> dict[str, float]:
    """``KR_z``, ``Kw_z``, ``KI_z`` of ``g_self`` scaled to the simulated yaw drag."""
    from cfrl.control.lee import LeeParams
    from cfrl.control.power import THRUST2TORQUE
    from cfrl.model import DEFAULT_MODEL as M

    scale = float(THRUST2TORQUE) / (M.km / M.kf)
    p = LeeParams()
    return {n: getattr(p, n) * scale for n in ("KR_z", "Kw_z", "KI_z")}


def lee_z_step_model() -> dict:
    """The Lee's altitude loop, linearised about hover on the simulated drone.

    ``controller_lee.c`` asks for the thrust ``m_L·(g + Kp·e + Kd·ė)`` with its own mass
    ``m_L`` (0.029 kg, ``CF_MASS``); the force/torque distribution commands each motor
    ``F/4 · 65535 / THRUST_MAX`` (0.12 N); the simulated motor turns ``rpm = a·PWM + b`` and
    gives ``kf·rpm²``.  So an asked-for acceleration ``u`` gives the drone (mass ``m``) the
    acceleration ``k·u`` with ``k = (dT/dF) · m_L / m``, ``dT/dF = 2·kf·rpm_h·a·65535/0.12``
    at hover (rpm_h where four rotors hold ``m·g``).  The loop is then
    ``k·Kp / (s² + k·Kd·s + k·Kp)``: with Kp 7, Kd 4 (``g_self``) and the default model k is
    1.44, a 0.92 s rise and no overshoot (ζ 0.91).  Over a 0.3 m step k grows with the rotor
    speed (the map is quadratic): integrated by hand with the map it is 0.89 s, 1 % over;
    offline on the twin (no wall clock) 0.90 s and 2.5 %.
    """
    from physics_kit import linear_z_step

    from cfrl.control.lee import LeeParams
    from cfrl.model import DEFAULT_MODEL as M

    p = LeeParams()
    rpm_h = math.sqrt(M.mass * 9.81 / (4.0 * M.kf))
    k = 2.0 * M.kf * rpm_h * M.pwm2rpm_scale * 65535.0 / 0.12 * p.mass / M.mass
    return {"k": k, **linear_z_step(k * p.Kpos_Pz, k * p.Kpos_Dz, 1.0)}


@pytest.mark.timeout(120)
def test_z_step_flown_on_the_lee(sim_env: Path):
    lin = lee_z_step_model()
    # plain position setpoints: the step reaches the Lee as a step (the shaped mode folds
    # the Mellinger's loop in, which is not the loop flying)
    res = fly_step(axis="z", size=0.3, deck="lighthouse", settle_s=1.5, duration=3.0,
                   setpoints="position", log=sim_env / "lee_step.mcap")
    s = res.summary
    assert s["clock"] == "drone"
    assert "Lee controller selected" in s["preflight"]
    clock = s.get("sim_realtime")
    # The bar: the linear rise less 0.05 s (the map's stiffening over the step, 0.03 s by
    # hand) up to 30 % above it (the streamed 50 Hz setpoints, the Lighthouse estimate's
    # noise in the D term, a host falling behind: all only slow it), and under 8 % overshoot
    # (the model has none; the same allowance as the Mellinger's step test)
    for key in ("", "truth"):
        m = s[key] if key else s
        assert lin["rise_time_s"] - 0.05 <= m["rise_time_s"] <= 1.3 * lin["rise_time_s"], (key, m, lin, clock)
        assert m["overshoot"] < 0.08 and m["peak"] == pytest.approx(1.0, abs=0.08), (key, m, clock)
    log = read_flight(s["log"])
    assert [e.phase for e in log.events][-2:] == ["landing", "landed"]
