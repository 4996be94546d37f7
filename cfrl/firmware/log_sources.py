"""Where every log variable of the catalog reads its value in a running :class:`Firmware`.

Units are the firmware's: m, m/s, degrees (``stateEstimate.pitch`` and ``stabilizer.pitch``
with the legacy inverted sign), deg/s for the gyro, g for accelerations, V, PWM counts.
``stateEstimateZ`` is the firmware's compressed state: mm, mm/s, milli-g, milliradian/s.
``simTruth`` is the simulation's ground truth (not on a real drone): position m, velocity m/s,
yaw degrees, so a flight can show how far the estimate (e.g. the Flow deck's) drifted.
``controller.*`` is the PID's internals (zero while the Mellinger flies); ``ctrlMel.*`` the
Mellinger's.  Variables of hardware the simulated drone lacks read 0 (magnetometer; a CF2.1
has none) or a fixed value (radio RSSI).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from cfrl.control.lee import LOG_NAMES as LEE_LOG_NAMES
from cfrl.control.lee import log_value
from cfrl.firmware.kalman_estimator import kalman_log_getters
from cfrl.firmware.memory import TYPE_LH
from cfrl.geometry import RAD2DEG, legacy_rpy_deg

if TYPE_CHECKING:
    from cfrl.firmware.firmware import Firmware

Getter = Callable[[], float | int]


def log_getters(fw: Firmware) -> dict[str, Getter]:
    """A getter per catalog log name, reading ``fw``'s current state."""
    est = fw.estimator
    g: dict[str, Getter] = {}

    def vec(prefix: str, source: Callable[[], list[float]], names: str = "xyz",
            scale: float = 1.0) -> None:
        for i, n in enumerate(names):
            g[f"{prefix}.{n}"] = (lambda i=i: source()[i] * scale)

    vec("acc", lambda: est.sens.acc)
    vec("gyro", lambda: est.sens.gyro)
    # raw counts of the BMI088 at ±2000 °/s: 16.384 LSB per °/s
    vec("gyro", lambda: est.sens.gyro, ("xRaw", "yRaw", "zRaw"), 16.384)
    for n in "xyz":
        g[f"mag.{n}"] = lambda: 0.0
    g["baro.asl"] = lambda: est.sens.baro_asl
    g["baro.temp"] = lambda: est.sens.baro_temp
    g["baro.pressure"] = lambda: est.sens.baro_pressure

    vec("stateEstimate", lambda: est.est.pos)
    vec("stateEstimate", lambda: est.est.vel, ("vx", "vy", "vz"))
    vec("stateEstimate", lambda: est.est.acc_g, ("ax", "ay", "az"))
    vec("stateEstimate", lambda: legacy_rpy_deg(est.est.quat), ("roll", "pitch", "yaw"))
    vec("stateEstimate", lambda: est.est.quat, ("qx", "qy", "qz", "qw"))
    vec("stateEstimateZ", lambda: est.est.pos, "xyz", 1000.0)
    vec("stateEstimateZ", lambda: est.est.vel, ("vx", "vy", "vz"), 1000.0)
    vec("stateEstimateZ", lambda: est.est.acc_g, ("ax", "ay", "az"), 1000.0)
    vec("stateEstimateZ", lambda: est.sens.gyro, ("rateRoll", "ratePitch", "rateYaw"),
        1000.0 / RAD2DEG)
    vec("stabilizer", lambda: legacy_rpy_deg(est.est.quat), ("roll", "pitch", "yaw"))
    g["stabilizer.thrust"] = lambda: fw.control.thrust
    g["stabilizer.intToOut"] = lambda: 1000  # sensor-to-motor latency, µs: one tick

    sp = lambda: fw.active_setpoint  # noqa: E731 - a short alias keeps the table readable
    vec("ctrltarget", lambda: sp().pos)
    vec("ctrltarget", lambda: sp().vel, ("vx", "vy", "vz"))
    vec("ctrltarget", lambda: sp().acc, ("ax", "ay", "az"))
    g["ctrltarget.roll"] = lambda: sp().roll
    g["ctrltarget.pitch"] = lambda: sp().pitch
    g["ctrltarget.yaw"] = lambda: sp().yaw_rate
    g["ctrltarget.thrust"] = lambda: sp().thrust
    for axis in ("x", "y", "z", "roll", "pitch", "yaw", "quat"):
        g[f"ctrltarget.mode_{axis}"] = (lambda a=axis: int(getattr(sp(), f"mode_{a}")))
    # The position PID's targets (position_controller_pid.c's posCtl group), which cfclient's
    # shipped PID_tuning/Position.json logs: the setpoint position and velocity.
    vec("posCtl", lambda: sp().pos, ("targetX", "targetY", "targetZ"))
    vec("posCtl", lambda: sp().vel, ("targetVX", "targetVY", "targetVZ"))

    mel = lambda: fw.stabilizer.mel  # noqa: E731
    ctl = lambda: fw.control  # noqa: E731
    g["ctrlMel.cmd_thrust"] = lambda: ctl().thrust
    g["ctrlMel.cmd_roll"] = lambda: ctl().roll
    g["ctrlMel.cmd_pitch"] = lambda: ctl().pitch
    g["ctrlMel.cmd_yaw"] = lambda: ctl().yaw
    g["ctrlMel.r_roll"] = lambda: math.radians(est.sens.gyro[0])
    g["ctrlMel.r_pitch"] = lambda: -math.radians(est.sens.gyro[1])
    g["ctrlMel.r_yaw"] = lambda: math.radians(est.sens.gyro[2])
    g["ctrlMel.accelz"] = lambda: est.sens.acc[2]
    g["ctrlMel.i_err_x"] = lambda: mel().i_error_x
    g["ctrlMel.i_err_y"] = lambda: mel().i_error_y
    g["ctrlMel.i_err_z"] = lambda: mel().i_error_z
    for i, n in enumerate(("zdx", "zdy", "zdz")):
        g[f"ctrlMel.{n}"] = (lambda i=i: mel().z_axis_desired[i])

    def lee_value(name: str) -> float:
        lee = fw.stabilizer.lee
        return log_value(lee.params, lee.state, name)

    for n in LEE_LOG_NAMES:
        g[f"ctrlLee.{n}"] = (lambda n=n: lee_value(n))

    def pid_value(name: str) -> float:
        if fw.stabilizer.controller != "pid":
            return 0.0
        return fw.stabilizer.pid.log_values().get(name, 0.0)

    for n in ("cmd_thrust", "cmd_roll", "cmd_pitch", "cmd_yaw", "r_roll", "r_pitch", "r_yaw",
              "actuatorThrust", "roll", "pitch", "yaw", "rollRate", "pitchRate", "yawRate"):
        g[f"controller.{n}"] = (lambda n=n: pid_value(f"controller.{n}"))
    g["controller.accelz"] = lambda: est.sens.acc[2]

    def pid_term(group: str, axis: str, term: str) -> float:
        if fw.stabilizer.controller != "pid":
            return 0.0
        att = fw.stabilizer.pid.attitude
        obj = getattr(att, axis if group == "pid_attitude" else f"{axis}_rate")
        return float(getattr(obj, f"out_{term}"))

    for group in ("pid_attitude", "pid_rate"):
        for axis in ("roll", "pitch", "yaw"):
            for term in ("P", "I", "D", "FF"):
                g[f"{group}.{axis}_out{term}"] = (
                    lambda gr=group, a=axis, t=term: pid_term(gr, a, t.lower()))
    # rates (statsCnt, events per second): the 1 kHz stabilizer loop; the Kalman filter's
    # 100 Hz prediction and finalisation when a positioning deck selects it (the simulated
    # estimator is a noise model, so its measurement-update rate is not modelled: 0)
    g["stabilizer.rtStab"] = lambda: 1000.0
    kal = fw.options.deck != "none"
    g["kalman.rtPred"] = lambda: 100.0 if kal else 0.0
    g["kalman.rtFinal"] = lambda: 100.0 if kal else 0.0
    g["kalman.rtUpdate"] = lambda: 0.0
    # health.c: results of the propeller and battery tests, which the simulation never runs
    for n in ("motorPass", "batterySag", "batteryPass", "motorTestCount",
              *(f"motorVar{a}M{m}" for m in range(1, 5) for a in "XY")):
        g[f"health.{n}"] = lambda: 0

    for i in range(4):
        g[f"motor.m{i + 1}"] = (lambda i=i: fw.pwm[i])
        g[f"motor.m{i + 1}req"] = (lambda i=i: fw.pwm[i])
        g[f"motor.m{i + 1}_rpm"] = (lambda i=i: fw.truth_rpm[i])

    bat = fw.battery
    g["pm.vbat"] = lambda: bat.vbat
    g["pm.vbatMV"] = lambda: bat.vbat * 1000.0
    g["pm.extVbat"] = lambda: 0.0
    g["pm.extVbatMV"] = lambda: 0
    g["pm.extCurr"] = lambda: 0.0
    g["pm.chargeCurrent"] = lambda: 0.0
    g["pm.state"] = lambda: bat.state
    g["pm.batteryLevel"] = lambda: bat.level_percent

    vec("kalman", lambda: est.est.pos, ("stateX", "stateY", "stateZ"))
    vec("kalman", lambda: _body(est.est.vel, est.est.quat), ("statePX", "statePY", "statePZ"))
    for n in ("stateD0", "stateD1", "stateD2", "varD0", "varD1", "varD2"):
        g[f"kalman.{n}"] = (lambda n=n: 0.0 if n.startswith("state") else 1e-6)
    vec("kalman", lambda: est.est.var_pos, ("varX", "varY", "varZ"))
    vec("kalman", lambda: est.est.var_vel, ("varPX", "varPY", "varPZ"))
    # kalman.q0..q3 are w, x, y, z
    vec("kalman", lambda: (est.est.quat[3], *est.est.quat[:3]), ("q0", "q1", "q2", "q3"))
    # while the port of the firmware's filter runs, the kalman group is its own state
    g.update(kalman_log_getters(est, g))

    g["range.zrange"] = lambda: est.sens.zrange_mm
    g["motion.motion"] = lambda: int(est.sens.squal > 0)
    g["motion.deltaX"] = lambda: est.sens.flow_dx
    g["motion.deltaY"] = lambda: est.sens.flow_dy
    g["motion.shutter"] = lambda: 1500 if est.sens.squal else 0
    g["motion.squal"] = lambda: est.sens.squal
    g["motion.std"] = lambda: float(fw.params["motion.flowStdFixed"])

    lh = fw.options.deck == "lighthouse"
    vec("lighthouse", lambda: est.sens.lighthouse_pos)
    g["lighthouse.status"] = lambda: 2 if lh else 0
    g["lighthouse.bsActive"] = lambda: 0x3 if lh else 0
    g["lighthouse.bsAvailable"] = lambda: 0x3 if lh else 0
    g["lighthouse.bsReceive"] = lambda: 0x3 if lh else 0
    g["lighthouse.bsCalCon"] = lambda: 0x3 if lh else 0
    g["lighthouse.bsCalUd"] = lambda: 0
    g["lighthouse.comSync"] = lambda: int(lh)
    g["lighthouse.delta"] = lambda: 0.0

    def lh_mask(calibration: bool) -> int:
        # the geometry / calibration memory's valid flags, as lighthouse_position_est.c keeps
        mems = fw.memory.of_type(TYPE_LH)
        return mems[0].valid_mask(calibration) if mems else 0

    g["lighthouse.bsGeoVal"] = lambda: lh_mask(False)
    g["lighthouse.bsCalVal"] = lambda: lh_mask(True)

    vec("locSrv", lambda: fw.ext_pos)
    vec("locSrv", lambda: fw.ext_quat, ("qx", "qy", "qz", "qw"))
    sup = fw.supervisor
    g["supervisor.info"] = lambda: sup.info
    g["supervisor.accNorm"] = lambda: sup.acc_norm
    g["sys.canfly"] = lambda: int(sup.can_fly)
    g["sys.isFlying"] = lambda: int(sup.is_flying)
    g["sys.isTumbled"] = lambda: int(sup.tumbled)
    g["radio.rssi"] = lambda: 40
    g["radio.isConnected"] = lambda: int(fw.link_connected)
    g["crtp.rxRate"] = lambda: fw.rx_rate
    g["crtp.txRate"] = lambda: fw.tx_rate

    vec("simTruth", lambda: fw.truth_pos)
    vec("simTruth", lambda: fw.truth_vel, ("vx", "vy", "vz"))
    g["simTruth.yaw"] = lambda: legacy_rpy_deg(fw.truth_quat)[2]
    return g


def _body(v: list[float], q: list[float]) -> tuple[float, float, float]:
    """World vector ``v`` in the body frame of quaternion ``q`` (x, y, z, w)."""
    x, y, z, w = q
    r = ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
         (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
         (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
    return tuple(r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2] for i in range(3))  # type: ignore[return-value]
