"""The out-of-tree controller of the simulated firmware: an exported app's own C, run by the twin.

``sim://?app=DIR`` (``cfrl sim serve --app DIR``) builds the app folder with the host's C
compiler (:mod:`cfrl.onboard.host_build`) and loads it into the drone, as a firmware built
with ``CONFIG_CONTROLLER_OOT`` links it.  ``stabilizer.controller`` = :data:`OOT_CONTROLLER`
(``ControllerTypeOot``: 6, after Lee in ``controller.h``'s enum) then selects it: the
stabilizer tick calls ``controllerOutOfTree(control, setpoint, sensors, state, tick)`` with

- ``setpoint_t`` the commander's setpoint of this tick (after the supervisor's override),
  positions m, velocities m/s, attitude deg (legacy pitch sign), rates deg/s, thrust PWM;
- ``sensorData_t``: acc Gs and gyro deg/s as the stabilizer has them (the gyro low-pass
  filtered, as the IMU task delivers it), baro; no magnetometer (zeros);
- ``state_t``: the estimate: attitude deg (legacy pitch sign), quaternion, position m,
  velocity m/s, acc Gs without gravity;
- the tick count since boot (``stabilizerStep_t``),

and turns ``control_t`` into motor commands as the firmware's power distribution does for the
legacy mode.  ``crtpIsConnected`` is the twin's link (a packet within the last second),
``crtpCommanderHighLevelLand`` plans the twin's high-level landing, ``controllerPid`` runs the
twin's PID controller on this tick's setpoint and estimate.  The force-torque and
per-motor-force modes are not modelled: a tick that writes one gives zero motors and is
counted as an error (:meth:`Firmware.record_error`).

The firmware functions the app calls act on the twin: ``paramGetVarId`` / ``paramSetInt`` /
``paramGetInt`` on its parameter table (with the write hooks a client's write runs: a
``motorPowerSet`` write reaches the motors as one from the host would); the attitude and rate
PIDs (``attitudeControllerCorrect*``, ``GetActuatorOutput``, ``GetYawMaxDelta``) on the twin's
PID controller's own loops, shared with the PID controller as the firmware's
``attitude_pid_controller.c`` is (``attitudeControllerInit`` does nothing once they exist, as
its ``isInit`` guard does).  The app's parameter and log groups join the twin's TOCs (their
values are the C variables'), so a client arms it through cflib as on a real drone.
"""

from __future__ import annotations

import atexit
import ctypes as C
import shutil
import tempfile
from pathlib import Path
from typing import Any

from cfrl.control.mellinger import ControlOutput
from cfrl.control.pid import legacy_attitude_deg
from cfrl.control.pid_attitude import AttitudeRates
from cfrl.errors import ConfigError
from cfrl.firmware.catalog import ParamSpec
from cfrl.firmware.cvalues import LOG_TYPE_CODES, PARAM_CODE_OF, PARAM_TYPE_CODES, CType
from cfrl.firmware.toc import TocEntry
from cfrl.onboard.host_build import AppVar, HostApi, HostApp, build_app

OOT_CONTROLLER = 6
"""``ControllerTypeOot`` in a build with ``CONFIG_CONTROLLER_OOT``."""
_CTYPES = {"uint8_t": C.c_uint8, "uint16_t": C.c_uint16, "uint32_t": C.c_uint32, "int8_t": C.c_int8,
           "int16_t": C.c_int16, "int32_t": C.c_int32, "float": C.c_float}
_BUILT: dict[str, Path] = {}
"""App folder → the library built from it in this process (rebuilt when its C changes)."""


def built_library(app_dir: Path) -> Path:
    """The app built once per process and folder content (ConfigError without a compiler)."""
    from cfrl.onboard.host_build import app_sources

    key = str(Path(app_dir).resolve()) + ":" + ",".join(
        f"{p.name}:{p.stat().st_mtime_ns}:{p.stat().st_size}" for p in app_sources(app_dir))
    lib = _BUILT.get(key)
    if lib is None or not lib.is_file():
        lib = build_app(app_dir)
        _BUILT[key] = lib
        atexit.register(shutil.rmtree, lib.parent, True)  # the build folder goes with the process
    return lib


def _param_ctype(code: int) -> CType:
    t = PARAM_TYPE_CODES.get(code & 0x0F)
    if t is None:
        raise ConfigError(f"the app's parameter type 0x{code:02x} is not one the twin knows")
    return t


class OotController:
    """One drone's loaded app and its bindings to the firmware ``fw`` (see the module)."""

    def __init__(self, fw: Any, app_dir: Path) -> None:
        self.fw = fw
        lib = built_library(app_dir)
        # a private copy per drone: dlopen shares one image per path, and each drone's app
        # statics are its own RAM
        self._dir = Path(tempfile.mkdtemp(prefix="cfrl-oot-"))
        own = self._dir / lib.name
        shutil.copyfile(lib, own)
        self.app = HostApp(own, HostApi(
            param_id=self._param_id, param_set=self._param_set, param_get=self._param_get,
            att_init=self._att_init, att_correct=self._att_correct, rate_correct=self._rate_correct,
            actuator=lambda: self.fw.stabilizer.pid.attitude.actuator_output(),
            yaw_max_delta=lambda: float(self.fw.stabilizer.pid.config.yaw_max_delta),
            link_up=lambda: bool(self.fw.link_connected), pid=self._pid, land=self._land))
        self._gyro: Any = (0.0, 0.0, 0.0)
        self.defaults = {v.name: self._read(v, _param_ctype(v.type_code)) for v in self.app.params}
        """The app's parameters as the C initialises them (restored at every boot)."""

    # -- the TOCs ----------------------------------------------------------------------------
    def param_specs(self) -> list[ParamSpec]:
        """The app's parameter group, for the end of the twin's parameter TOC."""
        out = []
        for v in self.app.params:
            t = _param_ctype(v.type_code)
            out.append(ParamSpec(TocEntry(self.app.param_group or "", v.name, t, PARAM_CODE_OF[t.name]),
                                 self.defaults[v.name], False, False))
        return out

    def log_entries(self) -> tuple[list[TocEntry], dict[str, Any]]:
        """The app's log group (entries and a getter each), for the end of the log TOC."""
        entries, getters = [], {}
        for v in self.app.logs:
            t = LOG_TYPE_CODES.get(v.type_code)
            if t is None:
                raise ConfigError(f"the app's log type {v.type_code} is not one the twin knows")
            e = TocEntry(self.app.log_group or "", v.name, t, v.type_code)
            entries.append(e)
            getters[e.full_name] = (lambda v=v, t=t: self._read(v, t))
        return entries, getters

    def boot(self) -> None:
        """At a (re)boot: the app's parameters back to their initial values, the TOC hooks."""
        for v in self.app.params:
            self._write(v, _param_ctype(v.type_code), self.defaults[v.name])
        group = self.app.param_group
        if group:
            by_name = {v.name: v for v in self.app.params}
            self.fw.params.on_write(group + ".*", lambda n, val: self._write(
                by_name[n.split(".", 1)[1]], _param_ctype(by_name[n.split(".", 1)[1]].type_code), val))

    @staticmethod
    def _read(v: AppVar, t: CType) -> float | int:
        return _CTYPES[t.name].from_address(v.address).value

    @staticmethod
    def _write(v: AppVar, t: CType, value: float | int) -> None:
        _CTYPES[t.name].from_address(v.address).value = t.convert(value)

    # -- the firmware functions the app calls ------------------------------------------------
    def _param_id(self, group: str, name: str) -> int:
        return self.fw.params.toc.ids.get(f"{group}.{name}", -1)

    def _param_set(self, ident: int, value: int) -> None:
        p = self.fw.params
        if 0 <= ident < len(p.specs) and not p.specs[ident].readonly:
            p.write(ident, value)

    def _param_get(self, ident: int) -> int:
        p = self.fw.params
        return int(p.values[ident]) if 0 <= ident < len(p.values) else 0

    def _att_init(self, _dt: float) -> None:
        _ = self.fw.stabilizer.pid  # created (and initialised) once, as isInit guards it

    def _att_correct(self, actual: tuple[float, ...], desired: tuple[float, ...]
                     ) -> tuple[float, float, float]:
        r = self.fw.stabilizer.pid.attitude.correct_attitude(*actual, *desired)
        return r.roll, r.pitch, r.yaw

    def _rate_correct(self, actual: tuple[float, ...], desired: tuple[float, ...]) -> None:
        self.fw.stabilizer.pid.attitude.correct_rate(*actual, AttitudeRates(*desired))

    def _pid(self, tick: int) -> tuple[float, float, float, float]:
        from cfrl.firmware.setpoints import for_pid

        fw, est = self.fw, self.fw.estimator.est
        o = fw.stabilizer.pid.update(for_pid(fw.active_setpoint, fw._yaw_deg()), est.pos, est.vel, est.quat,
                                     self._gyro, tick)
        return o.thrust, o.roll, o.pitch, o.yaw

    def _land(self, height: float, duration: float) -> int:
        # crtpCommanderHighLevelLand: COMMAND_LAND_2, the current yaw kept, every group
        hlc = self.fw.hlc
        if hlc.blocked:
            return 16  # EBUSY, as handleCommand answers a blocked commander
        return int(hlc.planner.land(hlc.pos, hlc.yaw, height, hlc.yaw, duration, self.fw.now_ms / 1000.0))

    # -- the controller ----------------------------------------------------------------------
    def init(self) -> None:
        """``controllerOutOfTreeInit`` (``controllerInit`` on selection)."""
        self.app.init()

    def __call__(self, gyro_dps: Any, tick: int) -> ControlOutput:
        """One stabilizer tick of ``controllerOutOfTree``; the control as legacy commands."""
        fw, a = self.fw, self.app
        sp, est, sens = fw.active_setpoint, fw.estimator.est, fw.estimator.sens
        s = a.setpoint
        s.timestamp = sp.timestamp_ms & 0xFFFFFFFF
        s.attitude.roll, s.attitude.pitch, s.attitude.yaw = sp.roll, sp.pitch, sp.yaw
        r = s.attitudeRate
        r.roll, r.pitch, r.yaw = sp.roll_rate, sp.pitch_rate, sp.yaw_rate
        s.thrust = sp.thrust
        s.position.x, s.position.y, s.position.z = sp.pos
        s.velocity.x, s.velocity.y, s.velocity.z = sp.vel
        s.acceleration.x, s.acceleration.y, s.acceleration.z = sp.acc
        s.velocity_body = sp.velocity_body
        m = s.mode
        m.x, m.y, m.z, m.roll, m.pitch = (int(sp.mode_x), int(sp.mode_y), int(sp.mode_z), int(sp.mode_roll),
                                          int(sp.mode_pitch))
        m.yaw, m.quat = int(sp.mode_yaw), int(sp.mode_quat)
        n = a.sensors
        n.acc.x, n.acc.y, n.acc.z = sens.acc
        n.gyro.x, n.gyro.y, n.gyro.z = (float(g) for g in gyro_dps)
        n.baro.pressure, n.baro.temperature, n.baro.asl = sens.baro_pressure, sens.baro_temp, sens.baro_asl
        st = a.state
        q = est.quat
        st.attitude.roll, st.attitude.pitch, st.attitude.yaw = legacy_attitude_deg(q)
        st.attitudeQuaternion.x, st.attitudeQuaternion.y, st.attitudeQuaternion.z, st.attitudeQuaternion.w = q
        st.position.x, st.position.y, st.position.z = est.pos
        st.velocity.x, st.velocity.y, st.velocity.z = est.vel
        st.acc.x, st.acc.y, st.acc.z = est.acc_g
        self._gyro = gyro_dps
        c = a.step(tick)
        if c.controlMode != 0:
            fw.record_error(f"out-of-tree controller: control mode {c.controlMode} is not simulated")
            return ControlOutput(0.0, 0.0, 0.0, 0.0)
        # the app may write its own parameters (a lost link disarms it): the table reads them
        values, ids = fw.params.values, fw.params.toc.ids
        for v in a.params:
            values[ids[f"{a.param_group}.{v.name}"]] = self._read(v, _param_ctype(v.type_code))
        lg = c.u.legacy
        return ControlOutput(float(lg.thrust), float(lg.roll), float(lg.pitch), float(lg.yaw))

    def close(self) -> None:
        shutil.rmtree(self._dir, ignore_errors=True)
