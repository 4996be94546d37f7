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

import numpy as np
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


def lee_z_step_model(size: float = 0.3, dt: float = 1e-4) -> dict:
    """The Lee's altitude loop on the simulated drone, integrated by hand.

    ``controller_lee.c`` asks for the thrust ``F = m_L·(g + Kp·e − Kd·ż)`` (its own mass
    ``m_L`` 0.029 kg, ``CF_MASS``; Kp 7, Kd 4, ``g_self``; a position setpoint has no velocity,
    so ė = −ż); the force/torque distribution commands each motor ``F/4 · 65535 / THRUST_MAX``
    (0.12 N); the simulated motor turns ``rpm = a·PWM + b`` and gives ``kf·rpm²``, so the
    drone (mass ``m``) accelerates by ``(4·kf·rpm² − m·g)/m``.  From the hover equilibrium
    (where the four rotors hold ``m·g``: 3 mm above the reference, no integral) the reference
    steps by ``size``; rise 10–90 % and overshoot of the response.  Linearised about hover the
    loop is ``k·Kp / (s² + k·Kd·s + k·Kp)`` with ``k`` 1.44: 0.92 s, no overshoot; with the
    map's curvature 0.91 s for 0.3 m.
    """
    from cfrl.control.lee import LeeParams
    from cfrl.model import DEFAULT_MODEL as M

    p = LeeParams()
    g = 9.81

    def accel(e: float, vz: float) -> float:
        force = p.mass * (g + p.Kpos_Pz * e - p.Kpos_Dz * vz)
        pwm = min(max(force / 4.0 / 0.12 * 65535.0, 0.0), 65535.0)
        rpm = M.pwm2rpm_scale * pwm + M.pwm2rpm_const if pwm > 0 else 0.0
        return (4.0 * M.kf * rpm * rpm - M.mass * g) / M.mass

    rpm_h = math.sqrt(M.mass * g / (4.0 * M.kf))
    force_h = 4.0 * (rpm_h - M.pwm2rpm_const) / M.pwm2rpm_scale / 65535.0 * 0.12
    z0 = -(force_h / p.mass - g) / p.Kpos_Pz  # height over the old reference at equilibrium
    z, vz, zs = z0, 0.0, []
    for _ in range(int(5.0 / dt)):
        vz += accel(size - z, vz) * dt
        z += vz * dt
        zs.append((z - z0) / size)
    y = np.array(zs)
    t = np.arange(len(y)) * dt
    return {"rise_time_s": float(t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)]),
            "overshoot": max(0.0, float(y.max()) - 1.0)}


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
    # The bar: 10 % under the model's rise up to 30 % above it.  Measured 0.88-0.89 s (truth
    # and estimate, host load 2) and 0.90 s on the twin stepped without a wall clock: 1-4 %
    # quicker than the model, within the timing of the step (taken from the first 50 Hz
    # setpoint the drone got) and of the 100 Hz state log, less any rest the model lacks (not
    # traced).  Above: the streamed setpoints and the Lighthouse estimate's noise in the D term
    # only slow it.  The rise is timed on the drone's clock from the tick it took the step, so
    # a host that starves the drone does not move it (tests/services/test_flight_starved.py).
    # Under 8 % overshoot: the model's 0.1 % and the Mellinger step test's allowance.
    for key in ("", "truth"):
        m = s[key] if key else s
        assert 0.9 * lin["rise_time_s"] <= m["rise_time_s"] <= 1.3 * lin["rise_time_s"], (key, m, lin, clock)
        assert m["overshoot"] < 0.08 and m["peak"] == pytest.approx(1.0, abs=0.08), (key, m, clock)
    log = read_flight(s["log"])
    assert [e.phase for e in log.events][-2:] == ["landing", "landed"]
