"""The firmware PID port: pid.c arithmetic by hand, the cascade's conventions, and flights."""

import math

import numpy as np
import pytest

from cfrl.analysis.metrics import step_response, tracking
from cfrl.control.pid import PidController, cap_angle, legacy_attitude_deg
from cfrl.control.pid_core import PidGains, PidObject
from cfrl.control.pid_params import PARAM_TABLE
from cfrl.control.power import thrust_to_pwm
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.control.stabilizer import Stabilizer
from cfrl.control.trajectories import Helix, Hover, Step
from cfrl.errors import ConfigError
from cfrl.model import DEFAULT_MODEL, GRAVITY
from cfrl.sim.closed_loop import fly

LEVEL = (0.0, 0.0, 0.0, 1.0)
ZERO = (0.0, 0.0, 0.0)


def _yawed(deg: float) -> tuple[float, float, float, float]:
    h = math.radians(deg) / 2
    return (0.0, 0.0, math.sin(h), math.cos(h))


# --- pid.c -------------------------------------------------------------------------------


def test_one_pid_update_by_hand():
    pid = PidObject(PidGains(kp=2.0, ki=0.5, kd=0.1, kff=0.3), dt=0.01)
    pid.init(0.0, 0.01, 100.0, 20.0, False)
    pid.reset(1.0)
    pid.desired = 1.5
    out = pid.update(1.2)
    # P = 2·0.3; D on the measurement = 0.1·(−(1.2 − 1.0)/0.01); I = 0.5·(0.3·0.01); FF = 0.3·1.5
    assert pid.out_p == pytest.approx(0.6)
    assert pid.out_d == pytest.approx(-2.0)
    assert pid.out_i == pytest.approx(0.0015)
    assert pid.out_ff == pytest.approx(0.45)
    assert out == pytest.approx(0.6 - 2.0 + 0.0015 + 0.45)
    # the next D uses this measurement; the integral is updated before use and clamped
    pid.i_limit = 0.004
    pid.output_limit = 0.5
    out = pid.update(1.2)
    assert pid.out_d == 0.0
    assert pid.integ == pytest.approx(0.004)  # 0.003 + 0.003 clamped to the limit
    assert out == 0.5  # 0.6 + 0.002 + 0.45 clamped to the output limit


def test_yaw_pid_wraps_error_and_measurement_change():
    pid = PidObject(PidGains(kp=1.0, ki=0.0, kd=1.0), dt=1.0)
    pid.init(0.0, 1.0, 500.0, 15.0, False)
    pid.reset(-179.0)
    pid.desired = 175.0
    out = pid.update(179.0, is_yaw_angle=True)
    # error 175 − 179 = −4; the measurement moved −179 → 179, i.e. −2° across the seam
    assert pid.error == pytest.approx(-4.0)
    assert pid.deriv == pytest.approx(2.0)
    assert out == pytest.approx(-4.0 + 2.0)


def test_d_term_goes_through_the_lpf2p_filter():
    pid = PidObject(PidGains(kp=0.0, ki=0.0, kd=1.0), dt=0.01)
    pid.init(0.0, 0.01, 100.0, 20.0, True)
    pid.update(0.1)
    # first sample from a zero state: out = b0 · x; for 20 Hz at 100 Hz,
    # ohm = tan(π/5) = 0.7265425, b0 = ohm² / (1 + √2·ohm + ohm²) = 0.2065720
    assert pid.deriv == pytest.approx(0.2065720 * (-0.1 / 0.01), rel=1e-6)


# --- the cascade, number by number ---------------------------------------------------------


def test_z_error_thrust_by_hand():
    c = PidController()
    out = c.update(Setpoint(pos=(0.0, 0.0, 1.1)), (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO, tick=0)
    # position z: 2·0.1 + 0.5·(0.1·0.01) = 0.2005 m/s; velocity z: 25·0.2005 + 15·(0.2005·0.01)
    # = 5.042575; thrust = 1000 · 5.042575 + thrustBase 36000
    assert out.thrust == pytest.approx(41042.575, rel=1e-12)
    assert (out.roll, out.pitch, out.yaw) == (0.0, 0.0, 0.0)


def test_x_error_seen_in_the_yaw_frame_by_hand():
    # yawed 90° (nose along +y): a target 0.1 m along +x is 0.1 m to the drone's right
    c = PidController()
    out = c.update(Setpoint(pos=(0.1, 0.0, 1.0), yaw_deg=90.0), (0.0, 0.0, 1.0), ZERO, _yawed(90.0),
                   ZERO, tick=0)
    # body y: −0.1 m → vy = −0.2 m/s → roll = −(25·(−0.2) + 1·(−0.002)) = 5.002°
    assert c.roll_desired == pytest.approx(5.002)
    # attitude: 6·5.002 + 3·(5.002·0.002) = 30.042012 deg/s;
    # rate: 250·30.042012 + 500·(30.042012·0.002) = 7540.545… → int16 7540
    assert c.rate_desired.roll == pytest.approx(30.042012)
    assert out.roll == 7540.0
    assert out.pitch == 0.0 and out.yaw == 0.0 and out.thrust == 36000.0


def test_legacy_signs():
    th = math.radians(10.0)
    nose_up = (0.0, math.sin(-th / 2), 0.0, math.cos(-th / 2))  # about body y, negative = nose up
    assert legacy_attitude_deg(nose_up)[1] == pytest.approx(10.0)
    c = PidController()
    out = c.update(Setpoint(pos=(0.1, 0.0, 1.0)), (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO, tick=0)
    assert c.pitch_desired == pytest.approx(-5.002)  # a target ahead: nose down
    assert out.pitch < 0
    c = PidController()
    out = c.update(Setpoint(pos=(0.0, 0.0, 1.0), yaw_deg=10.0), (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO,
                   tick=0)
    # yaw: 6·10 + 1·0.02 = 60.02 deg/s; rate: 120·60.02 + 16.7·0.12004 = 7204.40…; control→yaw = −yaw
    assert out.yaw == -7204.0


def _two_ticks(stab: Stabilizer, *args) -> None:
    """Two 1 kHz stabilizer ticks on one state sample (a 2 ms physics step, as the kernel)."""
    stab.tick(*args)
    stab.tick(*args)


def test_loops_run_at_100_and_500_hz_over_two_tick_steps():
    stab = Stabilizer("pid")
    sp = Setpoint(pos=(0.0, 0.0, 1.0))
    thrust, roll = [], []
    for k in range(20):
        # the drone sinks and its roll rate changes every call: every loop has new input
        _two_ticks(stab, sp, (0.0, 0.0, 1.0 - 0.001 * k), ZERO, LEVEL, (float(k), 0.0, 0.0))
        thrust.append(stab.last.thrust)
        roll.append(stab.last.roll)
    # two 1 kHz ticks per call: the position loop (tick % 10 == 0) runs on every 5th call
    changed = [k for k in range(1, 20) if thrust[k] != thrust[k - 1]]
    assert changed == [5, 10, 15]
    assert all(roll[k] != roll[k - 1] for k in range(2, 20))  # the attitude loop on every call
    assert stab.tick_count == 40


def test_odd_ticks_hold_the_commands():
    c = PidController()
    first = c.update(Setpoint(pos=(0.0, 0.0, 1.1)), (0.0, 0.0, 1.0), ZERO, LEVEL, (5.0, 0, 0), tick=0)
    held = c.update(Setpoint(pos=(0.0, 0.0, 1.1)), (0.0, 0.0, 0.5), ZERO, LEVEL, (50.0, 0, 0), tick=1)
    assert (held.thrust, held.roll, held.pitch, held.yaw) == (first.thrust, first.roll, first.pitch,
                                                              first.yaw)


def test_mode_change_and_zero_thrust_reinitialise():
    c = PidController()
    for tick in range(50):
        c.update(Setpoint(pos=(0.0, 0.0, 1.2)), (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO, tick)
    assert c.position.pid_z.integ > 0 and c.position.pid_vz.integ > 0
    # a different mode combination re-initialises every PID from the current state (tick 51
    # runs no loop, so what is seen is the re-initialisation alone)
    c.update(Setpoint(mode=Mode.MANUAL, thrust=30000.0), (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO, 51)
    assert c.position.pid_z.integ == 0.0 and c.position.pid_vz.integ == 0.0
    assert c.position.pid_z.prev_measured == 1.0
    # manual with zero thrust: commands zeroed, the yaw target follows the estimate
    out = c.update(Setpoint(mode=Mode.MANUAL, thrust=0.0, yaw_rate_mode=True), (0.0, 0.0, 1.0), ZERO,
                   _yawed(30.0), (10.0, 10.0, 10.0), 52)
    assert (out.thrust, out.roll, out.pitch, out.yaw) == (0.0, 0.0, 0.0, 0.0)
    assert c.yaw_desired == pytest.approx(30.0)


def test_stop_through_the_stabilizer_reinitialises_the_pid():
    stab = Stabilizer("pid")
    sp = Setpoint(pos=(0.0, 0.0, 1.2))
    for _ in range(30):
        _two_ticks(stab, sp, (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO)
    assert stab.pid.position.pid_vz.integ > 0
    _two_ticks(stab, Setpoint(mode=Mode.STOP), (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO)
    assert stab.pid.position.pid_vz.integ == 0.0
    assert stab.last.thrust == 0.0


def test_velocity_setpoints():
    c = PidController()
    yaw90 = _yawed(90.0)
    world = Setpoint(vel=(1.0, 0.0, 0.3), xy_velocity_mode=True, z_velocity_mode=True,
                     yaw_rate_mode=True)
    c.update(world, (0.0, 0.0, 1.0), ZERO, yaw90, ZERO, tick=0)
    # world +x is the drone's right (−y body) when yawed 90°; z is world-frame
    assert c.position.pid_vx.desired == pytest.approx(0.0, abs=1e-12)
    assert c.position.pid_vy.desired == pytest.approx(-1.0)
    assert c.position.pid_vz.desired == pytest.approx(0.3)
    hover = Setpoint(pos=(0.0, 0.0, 1.0), vel=(1.0, 0.0, 0.0), xy_velocity_mode=True,
                     velocity_body=True, yaw_rate_mode=True)
    c.update(hover, (0.0, 0.0, 1.0), ZERO, yaw90, ZERO, tick=10)
    assert c.position.pid_vx.desired == 1.0 and c.position.pid_vy.desired == 0.0
    assert c.position.pid_z.desired == 1.0  # z absolute in a hover setpoint


def test_rate_mode_overrides_the_attitude_loop():
    c = PidController()
    sp = Setpoint(mode=Mode.MANUAL, rp_rate_mode=True, roll_rate_deg=40.0, pitch_rate_deg=-20.0,
                  thrust=40000.0)
    c.update(sp, (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO, tick=0)
    assert (c.rate_desired.roll, c.rate_desired.pitch) == (40.0, -20.0)


def test_yaw_rate_integrates_caps_and_respects_yaw_max_delta():
    c = PidController()
    sp = Setpoint(pos=(0.0, 0.0, 1.0), yaw_rate_mode=True, yaw_rate_deg=500.0)
    c.update(sp, (0.0, 0.0, 1.0), ZERO, _yawed(179.5), ZERO, tick=0)
    # the target starts at 0 (power-on), not at the estimate: 0 + 500·0.002
    assert c.yaw_desired == pytest.approx(1.0)
    c.yaw_desired = 179.5
    c.update(sp, (0.0, 0.0, 1.0), ZERO, _yawed(179.5), ZERO, tick=2)
    assert c.yaw_desired == pytest.approx(-179.5)  # 180.5 wrapped by capAngle
    assert cap_angle(-540.0) == -180.0 and cap_angle(541.0) == pytest.approx(-179.0)
    c.set_param("pid_attitude.yawMaxDelta", 10.0)
    c.yaw_desired = 1.0
    c.update(sp, (0.0, 0.0, 1.0), ZERO, _yawed(179.5), ZERO, tick=4)
    # 1 + 1 = 2° lies −177.5° from the estimate, beyond −10°: held at 179.5 − 10
    assert c.yaw_desired == pytest.approx(169.5)
    c.update(sp, (0.0, 0.0, 1.0), ZERO, _yawed(179.5), ZERO, tick=6)
    # 169.5 + 1 is within 10° of the estimate: it moves on
    assert c.yaw_desired == pytest.approx(170.5)


def _f32(x: float) -> float:
    return float(np.float32(x))


def test_yaw_target_integrates_in_float32_as_the_firmware():
    """The inputs of the tick that bench/pid_firmware_crosscheck.py once failed on (run
    filters_on_yawMaxDelta30, tick 38042, yaw torque 2 units off): the yaw target was last set
    from the estimate by a zero-thrust tick (bench tick 37629, its quaternion below), then
    integrated 165 attitude ticks at 23.067…°/s (a velocity setpoint) and 42 at 12.065…°/s (the
    carefree rpyt setpoint, roll −5.546°, pitch 5.640°, thrust 26728), never clamped by
    yawMaxDelta.  The state after the reset is ours: pure yaw 2° behind the ideal target,
    turning at the setpoint's rate.  Expected values: the firmware's controller_pid.c & co
    (crazyflie-firmware 2026.08-2-g2a18fc29) compiled with gcc by the bench's harness, fed
    these rows, printing pidYaw.desired (= attitudeDesired.yaw) and control.yaw.  Integrating
    in double instead puts the target 1.4e-3° off at tick 414 and the yaw torque 12 units off
    at the end (each float32 addition near 150° rounds by up to 7.6e-6°)."""
    stab = Stabilizer("pid")
    for name, value in (("pid_attitude.attFiltEn", 1), ("pid_rate.rateFiltEn", 1),
                        ("pid_attitude.yawMaxDelta", 30.0)):
        stab.pid.set_param(name, value)
    stab.pid.reset()
    q0 = (0.02987419255077839, -0.05596454069018364, 0.9476243853569031, 0.3130231499671936)
    r1, r2 = _f32(23.067195892333984), _f32(12.065237998962402)
    zero = Setpoint(mode=Mode.MANUAL, yaw_rate_mode=True, yaw_rate_deg=r1, thrust=0.0)
    seg1 = Setpoint(mode=Mode.MANUAL, yaw_rate_mode=True, yaw_rate_deg=r1, thrust=30000.0)
    seg2 = Setpoint(mode=Mode.MANUAL, yaw_rate_mode=True, yaw_rate_deg=r2, thrust=26728.0,
                    roll_deg=_f32(-5.546372698123179), pitch_deg=_f32(5.6396218569686685))
    yaw = 143.672028 - 2.0
    for tick in range(2 + 330 + 3000):
        stab.tick_count = tick
        if tick < 2:
            stab.tick(zero, (0.0, 0.0, 1.0), ZERO, q0, ZERO)
            continue
        sp = seg1 if tick < 2 + 330 else seg2
        yaw += sp.yaw_rate_deg / 1000.0
        h = math.radians(yaw) / 2
        quat = (0.0, 0.0, _f32(math.sin(h)), _f32(math.cos(h)))
        stab.tick(sp, (0.0, 0.0, 1.0), ZERO, quat, (0.0, 0.0, sp.yaw_rate_deg))
        if tick == 414:  # the bench's tick 38042: its firmware yaw target, as a float32
            assert stab.pid.yaw_desired == 152.29624938964844
            assert abs(stab.last.yaw - 500.0) <= 1.0  # the firmware's 500, to 1 int16 unit
    assert stab.pid.yaw_desired == _f32(-172.530746)  # the firmware's, printed to 9 digits
    assert abs(stab.last.yaw - -170.0) <= 1.0  # the bench's tolerance, 1 int16 unit


# --- parameters ----------------------------------------------------------------------------


# The PID parameters as the firmware declares them (PARAM_ADD lines of
# src/modules/src/controller/attitude_pid_controller.c and position_controller_pid.c,
# crazyflie-firmware 2a18fc2), in declaration order; all float but the ones named in _FW_TYPES.
_FW_PARAMS = {
    "pid_attitude": "roll_kp roll_ki roll_kd roll_kff pitch_kp pitch_ki pitch_kd pitch_kff yaw_kp yaw_ki "
                    "yaw_kd yaw_kff yawMaxDelta attFiltEn attFiltCut",
    "pid_rate": "roll_kp roll_ki roll_kd roll_kff pitch_kp pitch_ki pitch_kd pitch_kff yaw_kp yaw_ki yaw_kd "
                "yaw_kff rateFiltEn omxFiltCut omyFiltCut omzFiltCut",
    "velCtlPid": "vxKp vxKi vxKd vxKFF vyKp vyKi vyKd vyKFF vzKp vzKi vzKd vzKFF",
    "posCtlPid": "xKp xKi xKd xKff yKp yKi yKd yKff zKp zKi zKd zKff thrustBase thrustMin rLimit pLimit "
                 "xVelMax yVelMax zVelMax",
}
_FW_TYPES = {"pid_attitude.attFiltEn": "int8", "pid_rate.rateFiltEn": "int8",
             "posCtlPid.thrustBase": "uint16", "posCtlPid.thrustMin": "uint16"}


def test_params_round_trip_with_firmware_names_and_types():
    c = PidController()
    p = c.params()
    firmware = [f"{g}.{n}" for g, names in _FW_PARAMS.items() for n in names.split()]
    assert sorted(p) == sorted(firmware) and len(firmware) == 62
    assert PidController.param_types() == {n: _FW_TYPES.get(n, "float") for n in firmware}
    assert list(PARAM_TABLE) == list(p)
    assert p["posCtlPid.thrustBase"] == 36000 and p["posCtlPid.thrustMin"] == 20000
    assert (p["velCtlPid.vzKp"], p["velCtlPid.vzKi"]) == (25.0, 15.0)
    assert (p["pid_rate.roll_kp"], p["pid_rate.roll_ki"], p["pid_rate.roll_kd"]) == (250.0, 500.0, 2.5)
    assert (p["pid_attitude.yaw_kp"], p["pid_attitude.yaw_kd"]) == (6.0, 0.35)
    assert PidController.param_types()["posCtlPid.thrustBase"] == "uint16"
    assert PidController.param_types()["pid_rate.rateFiltEn"] == "int8"
    types = PidController.param_types()
    new = {}
    for i, name in enumerate(p):
        if types[name] == "int8":
            new[name] = 1.0
        elif name.endswith("FiltCut"):
            new[name] = 10.0 + i
        else:
            new[name] = p[name] + 1.0 + i
        c.set_param(name, new[name])
    assert c.params() == new
    fresh = PidController()
    fresh.config = c.config  # the dataclass holds it all
    assert fresh.params() == new


def test_set_param_refuses_bad_input():
    c = PidController()
    with pytest.raises(ConfigError, match="unknown PID parameter 'posCtlPid.zkp'"):
        c.set_param("posCtlPid.zkp", 1.0)
    with pytest.raises(ConfigError, match="unknown"):
        c.set_param("ctrlMel.kp_xy", 1.0)
    with pytest.raises(ConfigError, match="uint16"):
        c.set_param("posCtlPid.thrustBase", 70000)
    with pytest.raises(ConfigError, match="uint16"):
        c.set_param("posCtlPid.thrustBase", 36000.5)
    with pytest.raises(ConfigError, match="finite"):
        c.set_param("pid_rate.roll_kp", float("nan"))
    with pytest.raises(ConfigError, match="Hz"):
        c.set_param("pid_rate.omxFiltCut", 300.0)
    assert c.params() == PidController().params()


def test_gains_act_live_and_filters_at_reset():
    c = PidController()
    c.set_param("posCtlPid.thrustBase", 38700)
    out = c.update(Setpoint(pos=(0.0, 0.0, 1.0)), (0.0, 0.0, 1.0), ZERO, LEVEL, ZERO, tick=0)
    assert out.thrust == 38700.0
    c.set_param("pid_rate.rateFiltEn", 1)
    assert not c.attitude.roll_rate.enable_d_filter  # read at boot, as the firmware does
    c.reset()
    assert c.attitude.roll_rate.enable_d_filter
    assert c.params()["posCtlPid.thrustBase"] == 38700  # reset keeps the parameters


# --- flights on the simulated CF2X -----------------------------------------------------------


@pytest.mark.parametrize("backend", ["numpy", "pybullet"])
def test_pid_hovers_for_10_s(backend):
    tr = fly(Hover(point=(0.0, 0.0, 1.0), duration=10.0), controller="pid", backend=backend)
    err = np.linalg.norm(tr.pos - tr.ref, axis=1)
    # the integrators start empty and thrustBase 36000 is below this model's hover PWM, so
    # the drone sags at hand-over (measured 3.5 cm) until the z integrators absorb it
    assert err.max() < 0.04
    assert err[tr.t >= 3.0].max() < 0.01
    hover_pwm = thrust_to_pwm(DEFAULT_MODEL.mass * GRAVITY / 4.0, DEFAULT_MODEL)
    assert tr.pwm[tr.t >= 9.0].mean() == pytest.approx(hover_pwm, rel=0.005)


def test_pid_z_step_is_the_outer_pi_loop_s():
    import control

    st = Step(start=(0.0, 0.0, 1.0), axis=2, size=0.5, t_step=1.0, duration=12.0)
    tr = fly(st, controller="pid")
    m = tr.t >= st.t_step
    t, z = tr.t[m] - st.t_step, tr.pos[m, 2]
    sm = step_response(t, z, 1.0, 1.5)
    # The firmware's z position PID (platform_defaults_cf2.h: PID_POS_Z_KP 2, PID_POS_Z_KI 0.5,
    # no D) commands a climb rate; with the inner velocity loop (vzKp 25) taken as ideal the
    # altitude follows ż = kp·e + ki·∫e, i.e. z/z_ref = (kp s + ki)/(s² + kp s + ki): its zero
    # gives the overshoot, 8.3 % peaking at 2.49 s (python-control, below).  The inner loop's
    # lag adds a little phase: within 1 point of overshoot and 0.1 s of peak time (measured
    # 8.2 % at 2.50 s).
    lin = control.step_info(control.tf([2.0, 0.5], [1.0, 2.0, 0.5]), T=np.arange(0.0, 11.0, 0.002))
    assert sm.overshoot == pytest.approx(lin["Overshoot"] / 100.0, abs=0.01)
    assert t[np.argmax(z)] == pytest.approx(lin["PeakTime"], abs=0.1)
    # the climb rate is clamped at max(zVelMax, 0.5)·velMaxOverhead = 1.0·1.1 m/s
    # (position_controller_pid.c); the 1 m/s the step first asks for stays under it
    assert np.max(np.diff(z) / np.diff(t)) < 1.1
    assert math.isfinite(sm.settling_time_s) and sm.settling_time_s > lin["PeakTime"]


@pytest.mark.parametrize("backend", ["numpy", "pybullet"])
def test_pid_helix_lags_as_a_position_only_pid(backend):
    h = Helix()
    tr = fly(h, controller="pid", backend=backend)
    tm = tracking(tr.pos, tr.ref)
    # measured RMSE x 6.6, y 6.3, z 2.1 cm: the firmware PID ignores the setpoint's velocity
    # in position mode, so on the circle it trails by speed / posCtlPid.xKp
    speed_xy = 2 * math.pi * h.radius * h.turns / h.duration
    lag = np.linalg.norm((tr.pos - tr.ref)[tr.t >= h.duration / 2, :2], axis=1)
    assert lag.mean() == pytest.approx(speed_xy / 2.0, rel=0.05)
    assert lag.std() < 0.002  # a steady trail, not an oscillation
    assert tm.rmse_m["z"] < 0.03
