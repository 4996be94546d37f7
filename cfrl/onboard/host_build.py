"""An exported onboard app built with the host's C compiler and loaded for the twin.

:func:`build_app` compiles the app folder's ``src/*.c`` (the policy and the out-of-tree
controller, as written by ``cfrl policies export --onboard``) against cfrl's own firmware
headers (:mod:`cfrl.onboard.host_headers`) plus the host shim into a shared library;
:class:`HostApp` loads it and exposes what the simulated firmware needs: the controller's three
entry points, the ``setpoint_t``/``sensorData_t``/``state_t``/``control_t`` structs with the
firmware's layout, the app's parameter and log tables (name, type, address), and the hooks the
firmware functions it calls go to (:class:`HostApi`).

Units are the firmware's at this boundary (m, m/s, deg, deg/s, Gs, PWM counts).
"""

from __future__ import annotations

import ctypes as C
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from cfrl.errors import ConfigError
from cfrl.onboard.host_headers import HEADERS, SHIM_C

COMPILER_ENV = "CC"
"""The compiler: ``$CC`` when set, else ``cc``, ``gcc`` or ``clang`` on the PATH."""


class Vec3(C.Structure):
    _fields_ = [("timestamp", C.c_uint32), ("x", C.c_float), ("y", C.c_float), ("z", C.c_float)]


class Attitude(C.Structure):
    _fields_ = [("timestamp", C.c_uint32), ("roll", C.c_float), ("pitch", C.c_float), ("yaw", C.c_float)]


class Quaternion(C.Structure):
    _fields_ = [("x", C.c_float), ("y", C.c_float), ("z", C.c_float), ("w", C.c_float)]


class Axis3f(C.Structure):
    _fields_ = [("x", C.c_float), ("y", C.c_float), ("z", C.c_float)]


class Baro(C.Structure):
    _fields_ = [("pressure", C.c_float), ("temperature", C.c_float), ("asl", C.c_float)]


class SensorData(C.Structure):
    """``sensorData_t`` (a build without ``LOG_SEC_IMU``): acc Gs, gyro deg/s, mag gauss."""

    _fields_ = [("acc", Axis3f), ("gyro", Axis3f), ("mag", Axis3f), ("baro", Baro),
                ("interruptTimestamp", C.c_uint64)]


class State(C.Structure):
    """``state_t``: attitude deg (legacy pitch sign), quaternion, position m, velocity m/s,
    acc Gs (gravity removed)."""

    _fields_ = [("attitude", Attitude), ("attitudeQuaternion", Quaternion), ("position", Vec3),
                ("velocity", Vec3), ("acc", Vec3)]


class SetpointMode(C.Structure):
    _fields_ = [(n, C.c_int) for n in ("x", "y", "z", "roll", "pitch", "yaw", "quat")]


class Setpoint(C.Structure):
    """``setpoint_t``."""

    _fields_ = [("timestamp", C.c_uint32), ("attitude", Attitude), ("attitudeRate", Attitude),
                ("attitudeQuaternion", Quaternion), ("thrust", C.c_float), ("position", Vec3),
                ("velocity", Vec3), ("acceleration", Vec3), ("jerk", Vec3),
                ("velocity_body", C.c_bool), ("mode", SetpointMode)]


class _Legacy(C.Structure):
    _fields_ = [("roll", C.c_int16), ("pitch", C.c_int16), ("yaw", C.c_int16), ("thrust", C.c_float)]


class _ForceTorque(C.Structure):
    _fields_ = [("thrustSi", C.c_float), ("torque", C.c_float * 3)]


class _ControlUnion(C.Union):
    _fields_ = [("legacy", _Legacy), ("ft", _ForceTorque), ("normalizedForces", C.c_float * 4)]


class Control(C.Structure):
    """``control_t``: the union of the three control modes, then ``controlMode``."""

    _fields_ = [("u", _ControlUnion), ("controlMode", C.c_int)]


class _Var(C.Structure):
    _fields_ = [("name", C.c_char_p), ("type", C.c_int), ("address", C.c_void_p)]


PARAM_ID = C.CFUNCTYPE(C.c_int, C.c_char_p, C.c_char_p)
PARAM_SET = C.CFUNCTYPE(None, C.c_int, C.c_int)
PARAM_GET = C.CFUNCTYPE(C.c_int, C.c_int)
ATT_INIT = C.CFUNCTYPE(None, C.c_float)
ATT_CORRECT = C.CFUNCTYPE(None, C.POINTER(C.c_float), C.POINTER(C.c_float))
RATE_CORRECT = C.CFUNCTYPE(None, C.POINTER(C.c_float))
ACTUATOR = C.CFUNCTYPE(None, C.POINTER(C.c_int16))
YAW_MAX_DELTA = C.CFUNCTYPE(C.c_float)
LINK_UP = C.CFUNCTYPE(C.c_int)
PID = C.CFUNCTYPE(None, C.c_uint32, C.POINTER(C.c_float))
LAND = C.CFUNCTYPE(C.c_int, C.c_float, C.c_float)


class _Api(C.Structure):
    _fields_ = [("param_id", PARAM_ID), ("param_set", PARAM_SET), ("param_get", PARAM_GET),
                ("att_init", ATT_INIT), ("att_correct", ATT_CORRECT), ("rate_correct", RATE_CORRECT),
                ("actuator", ACTUATOR), ("yaw_max_delta", YAW_MAX_DELTA), ("link_up", LINK_UP),
                ("pid", PID), ("land", LAND)]


@dataclass
class HostApi:
    """What the app's firmware calls do in the twin (Python callables, firmware units).

    ``param_id(group, name)`` → TOC id or −1; ``param_set(id, value)``; ``param_get(id)``;
    ``att_init(dt)``; ``att_correct(actual rpy, desired rpy)`` → desired rates;
    ``rate_correct(actual rates, desired rates)``; ``actuator()`` → (roll, pitch, yaw) int16;
    ``yaw_max_delta()`` deg; ``link_up()`` (``crtpIsConnected``); ``pid(tick)`` → the PID
    controller's (thrust, roll, pitch, yaw) on this tick's setpoint and state;
    ``land(height m, duration s)`` → the high-level commander's answer."""

    param_id: Callable[[str, str], int]
    param_set: Callable[[int, int], None]
    param_get: Callable[[int], int]
    att_init: Callable[[float], None]
    att_correct: Callable[[tuple[float, ...], tuple[float, ...]], tuple[float, float, float]]
    rate_correct: Callable[[tuple[float, ...], tuple[float, ...]], None]
    actuator: Callable[[], tuple[int, int, int]]
    yaw_max_delta: Callable[[], float]
    link_up: Callable[[], bool]
    pid: Callable[[int], tuple[float, float, float, float]]
    land: Callable[[float, float], int]


@dataclass(frozen=True)
class AppVar:
    """One parameter or log variable of the app: short name, firmware type code, address."""

    name: str
    type_code: int
    address: int


def find_compiler() -> str:
    """The host C compiler's path; ConfigError (one line) when there is none."""
    given = os.environ.get(COMPILER_ENV)
    names = [given] if given else ["cc", "gcc", "clang"]
    for n in names:
        path = shutil.which(n)
        if path:
            return path
    if given:
        raise ConfigError(f"the onboard app needs a C compiler to run in the twin (${COMPILER_ENV}={given} "
                          "is not one on the PATH)")
    raise ConfigError("the onboard app needs a C compiler to run in the twin (none of "
                      f"{', '.join(names)} on the PATH; set ${COMPILER_ENV})")


def app_sources(app_dir: Path) -> list[Path]:
    """The app's C files (``src/*.c``); ConfigError when the folder holds no app."""
    src = Path(app_dir) / "src"
    files = sorted(src.glob("*.c")) if src.is_dir() else []
    if not files:
        raise ConfigError(f"app={app_dir}: no src/*.c (write one with cfrl policies export VERSION "
                          "--onboard DIR)")
    return files


def build_app(app_dir: Path, out_dir: Path | None = None) -> Path:
    """Compile the app into a shared library (in ``out_dir``, default a fresh temp folder)
    and return its path; ConfigError with the compiler's first error line when it fails."""
    cc = find_compiler()
    sources = app_sources(app_dir)
    out = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="cfrl-app-"))
    inc = out / "include"
    inc.mkdir(parents=True, exist_ok=True)
    for name, text in HEADERS.items():
        (inc / name).write_text(text)
    shim = out / "cfrl_host_shim.c"
    shim.write_text(SHIM_C)
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()[:12]
    lib = out / f"cfrl_app_{digest}.so"
    cmd = [cc, "-shared", "-fPIC", "-O2", "-std=gnu11", "-Wall", "-Werror", "-Wno-unused-variable",
           "-I", str(inc), "-I", str(Path(app_dir) / "src"), *map(str, sources), str(shim), "-lm",
           "-o", str(lib)]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ConfigError(f"building the app {app_dir} with {cc}: {exc}") from None
    if res.returncode != 0:
        first = next((ln for ln in res.stderr.splitlines() if "error" in ln), res.stderr.strip()[:300])
        raise ConfigError(f"building the app {app_dir} with {cc} failed: {first}")
    return lib


class HostApp:
    """A built app, loaded (one per simulated drone: its statics are that drone's RAM)."""

    def __init__(self, lib_path: Path, api: HostApi) -> None:
        self.lib = C.CDLL(str(lib_path))
        for fn in ("controllerOutOfTreeInit", "controllerOutOfTreeTest", "controllerOutOfTree"):
            if not hasattr(self.lib, fn):
                raise ConfigError(f"the app {lib_path.name} defines no {fn}(): not an out-of-tree controller")
        self.lib.controllerOutOfTreeTest.restype = C.c_bool
        self.lib.controllerOutOfTree.argtypes = [C.POINTER(Control), C.POINTER(Setpoint),
                                                 C.POINTER(SensorData), C.POINTER(State), C.c_uint32]
        self.lib.controllerOutOfTree.restype = None
        self.control, self.setpoint = Control(), Setpoint()
        self.sensors, self.state = SensorData(), State()
        self._refs = (C.byref(self.control), C.byref(self.setpoint), C.byref(self.sensors),
                      C.byref(self.state))
        self._bind(api)
        self.param_group, self.params = self._table("cfrl_host_param_group", "cfrl_host_params")
        self.log_group, self.logs = self._table("cfrl_host_log_group", "cfrl_host_logs")

    def _bind(self, api: HostApi) -> None:
        def att_correct(i: C.Array, o: C.Array) -> None:
            r = api.att_correct((i[0], i[1], i[2]), (i[3], i[4], i[5]))
            o[0], o[1], o[2] = r

        def actuator(o: C.Array) -> None:
            o[0], o[1], o[2] = api.actuator()

        def pid(tick: int, o: C.Array) -> None:
            o[0], o[1], o[2], o[3] = api.pid(tick)

        # the callbacks must outlive every call into the library: kept on the instance
        self._api = _Api(
            PARAM_ID(lambda g, n: api.param_id(g.decode(), n.decode())),
            PARAM_SET(api.param_set), PARAM_GET(api.param_get), ATT_INIT(api.att_init),
            ATT_CORRECT(att_correct),
            RATE_CORRECT(lambda i: api.rate_correct((i[0], i[1], i[2]), (i[3], i[4], i[5]))),
            ACTUATOR(actuator), YAW_MAX_DELTA(api.yaw_max_delta), LINK_UP(lambda: int(bool(api.link_up()))),
            PID(pid), LAND(api.land))
        C.memmove(C.addressof(_Api.in_dll(self.lib, "cfrl_host_api")), C.addressof(self._api),
                  C.sizeof(_Api))

    def _table(self, group_sym: str, table_sym: str) -> tuple[str | None, list[AppVar]]:
        try:
            group = C.c_char_p(C.addressof(C.c_char.in_dll(self.lib, group_sym))).value
        except ValueError:
            return None, []
        base = C.addressof(_Var.in_dll(self.lib, table_sym))
        out = []
        for k in range(256):
            v = _Var.from_address(base + k * C.sizeof(_Var))
            if not v.name:
                break
            out.append(AppVar(v.name.decode(), int(v.type), int(v.address)))
        return (group or b"").decode(), out

    def init(self) -> None:
        """``controllerOutOfTreeInit``."""
        self.lib.controllerOutOfTreeInit()

    def test(self) -> bool:
        """``controllerOutOfTreeTest``."""
        return bool(self.lib.controllerOutOfTreeTest())

    def step(self, tick: int) -> Control:
        """``controllerOutOfTree`` on the structs as filled; returns the control it wrote."""
        c, s, n, st = self._refs
        self.lib.controllerOutOfTree(c, s, n, st, tick & 0xFFFFFFFF)
        return self.control
