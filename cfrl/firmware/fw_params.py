"""The simulated firmware's parameters that act: each write routed to the subsystem it sets.

Mixed into :class:`cfrl.firmware.firmware.Firmware` (its ``params``, ``stabilizer``,
``supervisor``, ``hlc``, ``legacy`` and ``battery``): ``ctrlMel.*`` to the Mellinger's gains
(taken as sent, no bounds, as the firmware), the PID groups to the PID port, ``ctrlLee.*`` to
the Lee port, ``ctrlAtt.*`` to the Brescianini port, ``stabilizer.controller`` to the
controller selection, ``hlCommander.*``, ``flightmode.*``, ``supervisor.*``, ``pm.*`` to their
subsystems, and ``system.assertInfo`` / ``doAssert`` / ``kalman.resetEstimation`` to requests
the tick acts on.

Parameters that act: ``ctrlMel.*`` (the Mellinger's gains, taken as sent, no bounds),
``pid_attitude`` / ``pid_rate`` / ``velCtlPid`` / ``posCtlPid`` (routed to the PID port),
``ctrlLee.*`` (the Lee's gains, inertia and mass, taken as sent), ``ctrlAtt.*`` (the
Brescianini's time constants, damping, mixing and fairness),
``stabilizer.controller`` and ``stabilizer.stop``, ``kalman.resetEstimation`` and
``kalman.initialX/Y/Z``, ``hlCommander.*``, ``flightmode.*`` (legacy commander), ``supervisor.*``,
``pm.lowVoltage`` / ``pm.criticalLowVoltage``, ``motorPowerSet.*``, ``powerDist.idleThrust``;
``deck.*`` are read-only and follow the deck option.  ``stabilizer.estimator`` reads 2 (Kalman)
with a positioning deck and 1 without, and is stored when written: the estimate always
follows the deck model.  The others hold what is written (subsystems not simulated).

Controllers: ``stabilizer.controller`` 1 selects the PID, 2 the Mellinger, 4 the
Brescianini (:mod:`cfrl.control.brescianini`), 5 the Lee (:mod:`cfrl.control.lee`; both with
force/torque output through the force/torque power distribution), 0 (auto, the power-on
value) the PID, as the firmware; the parameter then reads back the
controller that flies (1 from power-on, as the firmware's auto-select writes
``controllerGetType()`` back), so a write of 0 reads back 1.  When :mod:`cfrl.control.pid`
cannot be imported the simulation has no PID (1 and 0 fly the Mellinger, read back 2, and the
console says so).  Value 3 (INDI) flies in the firmware but is not simulated: the
controller in use stays, the console says so, and the parameter reads back the
one that stays — what the firmware reads back for a type it cannot switch to (6 and above,
silently, as it does).  The echo of the write carries the value sent, as
``paramWriteProcess`` echoes the packet.  A non-finite controller output (a NaN gain) gives
zero motors, as the STM32's float-to-integer conversion does, and restarts the controller; a
streamed setpoint with a NaN or infinite value is dropped at decode and counted
(:attr:`Firmware.setpoints_refused`).

A drone with an onboard app (``sim://?app=DIR``) is a build with ``CONFIG_CONTROLLER_OOT``:
there 6 (``ControllerTypeOot``) selects the app's out-of-tree controller and reads back 6
(:mod:`cfrl.firmware.oot`); without one, 6 is past ``ControllerType_COUNT`` and ignored.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from cfrl.control.gains import GAIN_NAMES
from cfrl.control.gains import GROUP as MEL_GROUP
from cfrl.errors import CfrlError
from cfrl.firmware.cfassert import DO_ASSERT_LINE, SYSTEM_FILE, FirmwareAssert
from cfrl.firmware.oot import OOT_CONTROLLER

try:  # the PID port is optional: without it the simulation flies the Mellinger only
    from cfrl.control import pid as _pid_module

    PID_AVAILABLE = True
except ImportError:
    _pid_module = None
    PID_AVAILABLE = False

_PID_GROUPS = ("pid_attitude", "pid_rate", "velCtlPid", "posCtlPid")
_CONTROLLER_NUMBERS = {"pid": 1, "mellinger": 2, "brescianini": 4, "lee": 5, "oot": OOT_CONTROLLER}
"""controllerGetType() of each simulated controller (controller.h:31-42)."""
_CONTROLLER_BY_NUMBER = {n: name for name, n in _CONTROLLER_NUMBERS.items() if name != "oot"}
"""The controllers every build has (the out-of-tree one only where an app is loaded)."""
_UNSIMULATED_CONTROLLERS = (3,)
"""INDI: in the firmware's table (controller.c:27-33), not in the twin."""
_LEE_GROUP = "ctrlLee"
_BRESCIANINI_GROUP = "ctrlAtt"


class ParamBindings:
    """Parameter writes to subsystems (see the module notes); state lives on the firmware."""

    params: Any
    stabilizer: Any
    supervisor: Any
    hlc: Any
    legacy: Any
    battery: Any
    controller_value: int
    _dump_assert_info: bool
    _reset_pending: bool

    def console(self, text: str) -> None:  # the firmware's console
        raise NotImplementedError

    def _param_ctype(self, name: str) -> Any:
        i = self.params.toc.ids.get(name)
        return None if i is None else self.params.specs[i].entry.ctype

    def _bind_params(self) -> None:
        p = self.params
        p.on_write(MEL_GROUP + ".*", lambda n, v: self._set_gain(n, v))
        for group in _PID_GROUPS:
            p.on_write(group + ".*", lambda n, v: self._set_pid(n, v))
        p.on_write(_LEE_GROUP + ".*", lambda n, v: self.stabilizer.lee.set_param(
            n.split(".", 1)[1], float(v)))
        p.on_write(_BRESCIANINI_GROUP + ".*", lambda n, v: self.stabilizer.brescianini.set_param(
            n.split(".", 1)[1], float(v)))
        p.on_write("stabilizer.controller", lambda n, v: self._select_controller(int(v)))
        p.on_write("stabilizer.stop", lambda n, v: setattr(self.supervisor, "param_stop", v != 0))
        p.on_write("kalman.resetEstimation", lambda n, v: self._request_reset(v))
        p.on_write("hlCommander.*", lambda n, v: self._apply_hlc_params())
        p.on_write("flightmode.*", lambda n, v: self._apply_flightmode())
        p.on_write("supervisor.*", lambda n, v: self._apply_supervisor_params())
        p.on_write("pm.*", lambda n, v: self._apply_pm_params())
        p.on_write("system.assertInfo", lambda n, v: self._request_assert_dump(v))
        p.on_write("system.doAssert", lambda n, v: self._do_assert(v))
        # apply power-on values (firmware defaults or EEPROM) to the subsystems
        for name in GAIN_NAMES:
            self._set_gain(f"{MEL_GROUP}.{name}", p[f"{MEL_GROUP}.{name}"])
        if PID_AVAILABLE:
            for name, value in p.by_name().items():
                if name.split(".")[0] in _PID_GROUPS and name in p.stored_at_boot:
                    self._set_pid(name, value)
        self._apply_hlc_params()
        self._apply_flightmode()
        self._apply_supervisor_params()
        self._apply_pm_params()
        self._select_controller(int(p["stabilizer.controller"]))

    def _set_gain(self, name: str, value: float | int) -> None:
        short = name.split(".", 1)[1]
        if short in GAIN_NAMES:
            # the firmware takes what it is sent: no bounds check here
            self.stabilizer.gains = dataclasses.replace(self.stabilizer.gains, **{short: float(value)})

    def _set_pid(self, name: str, value: float | int) -> None:
        if not PID_AVAILABLE:
            return
        try:
            self.stabilizer.pid.set_param(name, value)
        except CfrlError as exc:
            self.console(f"PID: {name} not applied ({exc})")

    def _select_controller(self, value: int) -> None:
        # stabilizer.c updateStateEstimatorAndControllerTypes (stabilizer.c:235-238): when the
        # parameter differs from controllerGetType() it calls controllerInit(value) and writes
        # controllerGetType() back into the parameter.  controllerInit (controller.c:40-43)
        # ignores a type >= ControllerType_COUNT (6 on a build without an out-of-tree
        # controller), so the old controller stays and its number is written back; 0 (auto)
        # becomes the PID (CONFIG_CONTROLLER_PID is not set on a default cf2 build, so the
        # #else, DEFAULT_CONTROLLER = ControllerTypePID, controller.c:48-66).  INDI (3) is
        # not simulated: the twin takes it as a type it cannot switch to, keeps flying the
        # controller it has and reads that one back, so the parameter always names the
        # controller that flies.
        if value in (0, 1):
            if PID_AVAILABLE:
                self.stabilizer.select("pid")
            else:
                self.stabilizer.select("mellinger")
                if value == 1:
                    self.console("CTRL: PID not in this simulation, flying Mellinger")
        elif value == OOT_CONTROLLER and self.stabilizer.oot is not None:
            # a build with CONFIG_CONTROLLER_OOT (sim://?app=DIR): ControllerTypeOot
            self.stabilizer.select("oot")
        elif value in _CONTROLLER_BY_NUMBER:
            self.stabilizer.select(_CONTROLLER_BY_NUMBER[value])
        elif value in _UNSIMULATED_CONTROLLERS:
            self.console(f"CTRL: controller {value} not simulated, keeping {self.stabilizer.controller}")
        # any other value: controllerInit returns at once, silently
        self.controller_value = _CONTROLLER_NUMBERS[self.stabilizer.controller]
        self.params.set_local("stabilizer.controller", self.controller_value)

    def _request_assert_dump(self, value: float | int) -> None:
        # printed by the idle hook (after the write's echo), which sets the parameter back to 0
        if value:
            self._dump_assert_info = True

    def _do_assert(self, value: float | int) -> None:
        # system.c doAssertCallback, run after the write is echoed into the transmit queue
        # (paramWriteProcess), so the reset loses the echo
        if value:
            raise FirmwareAssert(SYSTEM_FILE, DO_ASSERT_LINE)

    def _request_reset(self, value: float | int) -> None:
        if value:
            self._reset_pending = True

    def _apply_hlc_params(self) -> None:
        p = self.params
        self.hlc.takeoff_velocity = float(p["hlCommander.vtoff"])
        self.hlc.landing_velocity = float(p["hlCommander.vland"])
        self.hlc.group_mask = int(p["hlCommander.groupmask"])

    def _apply_flightmode(self) -> None:
        p, m = self.params, self.legacy.modes
        m.althold = bool(p["flightmode.althold"])
        m.poshold = bool(p["flightmode.poshold"])
        m.pos_set = bool(p["flightmode.posSet"])
        m.yaw_mode = int(p["flightmode.yawMode"])
        m.roll_angle = p["flightmode.stabModeRoll"] == 1
        m.pitch_angle = p["flightmode.stabModePitch"] == 1
        m.yaw_angle = p["flightmode.stabModeYaw"] == 1

    def _apply_supervisor_params(self) -> None:
        p, c = self.params, self.supervisor.config
        c.preflight_timeout_ms = int(p["supervisor.prefltTimeout"])
        c.landed_timeout_ms = int(p["supervisor.landedTimeout"])
        c.spinup_timeout_ms = int(p["supervisor.spinupTimeout"])
        c.tumble_check = bool(p["supervisor.tmblChckEn"])
        c.crash_detect_gs = float(p["supervisor.crashDetectGs"])

    def _apply_pm_params(self) -> None:
        self.battery.low_voltage = float(self.params["pm.lowVoltage"])
        self.battery.critical_voltage = float(self.params["pm.criticalLowVoltage"])
