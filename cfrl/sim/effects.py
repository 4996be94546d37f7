"""Effects identified from real flights, each switchable, between the controller and the rotors.

The default simulation maps the controller's motor command straight to rotor speed.  A real
Crazyflie 2.1 (see :mod:`cfrl.realdata.identify` for how each was found in the flights):

- **battery**: its rotors turn with the *voltage on the motor*, the PWM ratio times the
  loaded battery voltage, so a sagging battery turns the same PWM into less thrust.  The
  model's PWM map holds at ``v_ref``; at battery voltage V the map sees ``P·V/v_ref``.  The
  voltage comes from the real flight's log on replay, else from a battery model: rest voltage
  less a load sag (``r_load`` V per unit of mean thrust command) less a slow discharge.
- **compensation**: the firmware's ``motorsCompensateBatteryVoltage`` (crazyflie-firmware
  ``motors.c``, on for brushed CF2.x builds): the command u becomes the motor voltage its
  thrust needs, written as the ratio ``65535·volts/V`` with V low-passed (``stabilizer.c``:
  ``V += 0.01·(vbat − V)`` per 1 kHz tick, starting at 4.2 V); then ``powerDistributionCap``
  lowers all four by the excess of the highest over 65535.  Thus a low battery costs headroom:
  motors reach the cap sooner.  Two firmware generations (``compensation_curve``):
  ``quadratic`` (releases up to 2025.02): u read as "65536 ⇔ 60 g",
  ``volts(t) = −0.0006239·t² + 0.088·t``; ``cubic`` (2025.12 to 2026.08, the NanoBench
  flights' 2025.12.1 included, ``platform_defaults_cf2.h`` with the default CF2.1+
  propellers): u read as "65535 ⇔ ``THRUST_MAX`` 0.12 N per motor", the voltage the inverse of
  Bitcraze's thrust-stand cubic ``thrust(v) = c0 + c1·v + c2·v² + c3·v³`` (N per motor, v the
  motor voltage = battery voltage × PWM/65535), 0 below ``THRUST_MIN`` and below 2 V.
- **thrust curve** (``thrust_curve_k`` > 0): each rotor's thrust is ``k · thrust(v)`` of its
  motor voltage, the same thrust-stand cubic, instead of the model's PWM-to-rotor-speed map
  (whose thrust grows far more slowly with the voltage near hover: elasticity ≈ 1.5 against
  the cubic's ≈ 2.3 at 2.9 V).  ``k`` (the drone's thrust relative to Bitcraze's stand, its
  mass folded in) is identified from the flights (:func:`cfrl.realdata.identify.
  thrust_curve_fit`).  With the cubic compensation this makes thrust proportional to the
  command, as the firmware intends, whatever the battery below the cap.  The physics keeps its
  map: the actuator hands it the PWM at which the map gives that thrust (clipped at full PWM,
  so the base model must be strong enough; cf2x gives 0.148 N per rotor).
- **motor trim**: each rotor's speed per command relative to the others (a worn motor, a
  chipped prop); the attitude integrators then hold that motor higher, as the real ones do.
- **drag**: a force −m·k·v on the body's velocity (the fitted k, s⁻¹, is an aggregate of rotor
  drag and body drag), applied as an external force.

All functions are batched over N drones with per-drone parameters (arrays of shape (N,)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.errors import ConfigError
from cfrl.model import CF2X

PWM_MAX = 65535.0
FW_THRUST_FULL_G = 60.0
FW_VOLTS_A = -0.0006239
FW_VOLTS_B = 0.088
FW_VBAT_MIN = 2.0
"""Below this the firmware does not compensate (a damaged battery, ``motors.c``)."""
FW_FILTER_B = 0.01
"""The firmware's low-pass on the battery voltage, per 1 kHz stabilizer tick (``stabilizer.c``)."""
FW_FILTER_START_V = 4.2
VMOTOR2THRUST = (-0.02476537915958403, 0.06523793527519485, -0.026792504967750107, 0.006776789303971145)
"""Thrust (N per motor) against motor voltage v: c0 + c1·v + c2·v² + c3·v³, crazyflie-firmware
2025.12.1/2026.08 ``platform_defaults_cf2.h``, ``CONFIG_CRAZYFLIE_21_PLUS`` (the default)."""
FW_THRUST_MAX_N = 0.12
"""``THRUST_MAX``: the thrust per motor a command of 65535 stands for, N (same file)."""
FW_THRUST_MIN_N = 0.012817578393224994
"""``THRUST_MIN``: below it the cubic compensation writes 0 (its inversion is unique above)."""
CURVES = ("quadratic", "cubic")


@dataclass(frozen=True)
class Effects:
    """Which identified effects are simulated, and their constants (SI units).

    ``battery``/``compensation``/``drag_k``/``motor_trim`` as in the module notes; ``v_ref``
    V the battery voltage at which the model's PWM map holds; the battery model (used when no
    flight log gives the voltage): ``v_rest`` V, ``r_load`` V per unit of mean command
    (u/65536), ``drop_per_s`` V/s."""

    battery: bool = False
    compensation: bool = False
    drag_k: float = 0.0
    motor_trim: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    v_ref: float = 4.2
    v_rest: float = 4.1
    r_load: float = 0.6
    drop_per_s: float = 0.003
    compensation_curve: str = "quadratic"
    thrust_curve_k: float = 0.0

    def __post_init__(self) -> None:
        if self.compensation_curve not in CURVES:
            raise ValueError(f"compensation_curve must be one of {', '.join(CURVES)}, "
                             f"got {self.compensation_curve!r}")
        if not self.thrust_curve_k >= 0.0:
            raise ValueError(f"thrust_curve_k must be >= 0, got {self.thrust_curve_k!r}")

    @property
    def any(self) -> bool:
        return (self.battery or self.compensation or self.drag_k != 0.0 or self.motor_trim != (1.0,) * 4
                or self.thrust_curve_k > 0.0)

    def to_dict(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["motor_trim"] = list(self.motor_trim)
        # fields added later are written only when set, so older model files keep their sha256
        for name in _LATER:
            if d[name] == _LATER[name]:
                del d[name]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Effects:
        d = dict(d)
        if "motor_trim" in d:
            d["motor_trim"] = tuple(float(x) for x in d["motor_trim"])
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown effects {', '.join(sorted(unknown))}")
        return cls(**d)


_LATER = {"compensation_curve": "quadratic", "thrust_curve_k": 0.0}
NONE = Effects()


def fw_volts(thrust_g: np.ndarray) -> np.ndarray:
    """Motor voltage, V, the firmware's curve gives for ``thrust_g`` g."""
    return FW_VOLTS_A * thrust_g * thrust_g + FW_VOLTS_B * thrust_g


def fw_thrust_curve(volts: np.ndarray) -> np.ndarray:
    """Thrust per motor, N, of the firmware's thrust-stand cubic at motor voltage ``volts`` V
    (negative below about 0.43 V, where the fit leaves its data)."""
    c0, c1, c2, c3 = VMOTOR2THRUST
    v = np.asarray(volts, dtype=float)
    return c0 + v * (c1 + v * (c2 + v * c3))


def fw_motor_voltage(thrust_n: np.ndarray) -> np.ndarray:
    """Motor voltage, V, at which the cubic gives ``thrust_n`` N: its real root, by Cardano's
    formula as ``motorsCompensateBatteryVoltage`` (2025.12) computes it (``q``, ``r``, ``p``)."""
    c0, c1, c2, c3 = VMOTOR2THRUST
    p = -c2 / (3.0 * c3)
    r = c1 / (3.0 * c3)
    q = p**3 + (c2 * c1 - 3.0 * c3 * (c0 - np.asarray(thrust_n, dtype=float))) / (6.0 * c3 * c3)
    qrp = np.sqrt(q * q + (r - p * p) ** 3)
    return np.cbrt(q + qrp) + np.cbrt(q - qrp) + p


def compensate(u: np.ndarray, v_filtered: np.ndarray, curve: str | np.ndarray = "quadratic") -> np.ndarray:
    """The firmware's compensated ratios (N, 4) for commands ``u`` (N, 4) at the filtered
    battery voltage (N,) V, capped as ``powerDistributionCap`` does; ``curve`` (one for all,
    or (N,) per drone) picks the firmware generation (see the module notes)."""
    u = np.asarray(u, dtype=float)
    v = v_filtered[:, None]
    cubic = np.asarray(curve) == "cubic"
    pos = np.maximum(u, 0.0)
    v_ok = v >= FW_VBAT_MIN
    vv = np.maximum(v, FW_VBAT_MIN)
    quad = cub = None
    if not cubic.all():
        t = pos / 65536.0 * FW_THRUST_FULL_G
        quad = np.where(v_ok, PWM_MAX * fw_volts(t) / vv, u)
    if cubic.any():
        thrust = pos / PWM_MAX * FW_THRUST_MAX_N
        cub = PWM_MAX * fw_motor_voltage(np.maximum(thrust, FW_THRUST_MIN_N)) / vv
        # 2025.12 writes 0 below THRUST_MIN and below 2 V (the older code passed u through)
        cub = np.where((thrust >= FW_THRUST_MIN_N) & v_ok, cub, 0.0)
    if quad is None:
        p = cub
    elif cub is None:
        p = quad
    else:
        p = np.where(np.broadcast_to(cubic, (len(u),))[:, None], cub, quad)
    p = np.where(u > 0.0, p, 0.0)
    excess = np.maximum(p.max(axis=1, keepdims=True) - PWM_MAX, 0.0)
    return np.minimum(np.maximum(p - excess, 0.0), PWM_MAX)


ROW_PATH_MAX = 8
"""Up to this many drones an :class:`Actuator` steps each on plain floats (the same doubles as
the batched arrays; at n = 2 a batched step cost about 0.3 ms of small numpy calls, a third of
a population evaluation's physics step); more go through the arrays."""


@dataclass
class Actuator:
    """The command-to-rotor chain of N drones, one :class:`Effects` each; keeps the firmware's
    filtered battery voltage between steps.  ``dt`` s per step.  ``models`` (one airframe per
    drone) are needed where a drone's effects have a thrust curve: its PWM map is inverted."""

    effects: list[Effects]
    dt: float
    models: Sequence[CF2X] | None = None
    v_filtered: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.v_filtered = np.full(len(self.effects), FW_FILTER_START_V)
        e = self.effects
        self._trim = np.array([x.motor_trim for x in e], dtype=float)
        self._battery = np.array([x.battery for x in e])
        self._comp = np.array([x.compensation for x in e])
        self._curve = np.array([x.compensation_curve for x in e])
        self._v_ref = np.array([x.v_ref for x in e], dtype=float)
        self._v_rest = np.array([x.v_rest for x in e], dtype=float)
        self._r_load = np.array([x.r_load for x in e], dtype=float)
        self._drop = np.array([x.drop_per_s for x in e], dtype=float)
        self._k = np.array([x.thrust_curve_k for x in e], dtype=float)
        self._curved = self._k > 0.0
        if self._curved.any():
            if self.models is None or len(self.models) != len(e):
                raise ConfigError("an effects table with a thrust curve needs each drone's airframe "
                                  "(Actuator(effects, dt, models))")
            m = self.models
            self._kf = np.array([x.kf for x in m], dtype=float)[:, None]
            self._map = (np.array([x.pwm2rpm_scale for x in m], dtype=float)[:, None],
                         np.array([x.pwm2rpm_const for x in m], dtype=float)[:, None])
        # the firmware's filter runs at 1 kHz; over one step of dt it moves this fraction
        self._alpha = 1.0 - (1.0 - FW_FILTER_B) ** max(1.0, round(self.dt / 0.001))

    def battery_model(self, u: np.ndarray, t: float | np.ndarray) -> np.ndarray:
        """Loaded battery voltage (N,) V of the battery model for commands ``u`` (N, 4) at
        ``t`` s into the flight (one time for all, or (N,) each drone's own): the rest voltage,
        less the load of the command and the drop over the flight time.  The one battery model
        of the fast paths (replay, populations, the tuning and hover envs, ``sim://`` with a
        named model's effects)."""
        load = np.clip(u, 0.0, None).mean(axis=1) / 65536.0
        return self._v_rest - self._r_load * load - self._drop * t

    def step(self, u: np.ndarray, vbat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ratios the firmware writes (N, 4), the PWM the model's rotor map sees (N, 4)) for
        controller commands ``u`` (N, 4) at loaded battery voltage ``vbat`` (N,) V."""
        u = np.asarray(u, dtype=float)
        n = len(self.effects)
        if n > ROW_PATH_MAX:
            return self._step_batch(u, vbat)
        vb = np.broadcast_to(np.asarray(vbat, dtype=float).reshape(-1), (n,)).tolist()
        vf = self.v_filtered.tolist()
        ratios, seens = [], []
        for i in range(n):
            vf[i], r, s = self._step_row(i, u[i].tolist(), vb[i], vf[i])
            ratios.append(r)
            seens.append(s)
        self.v_filtered = np.array(vf)
        return np.array(ratios), np.array(seens)

    def step_one(self, u: Sequence[float], vbat: float) -> tuple[list[float], list[float]]:
        """:meth:`step` for a single drone on plain floats: (the four ratios, the four PWM the
        rotor map sees) for commands ``u`` at ``vbat`` V (the simulated firmware runs this
        every 1 ms tick of wall time)."""
        v, ratio, seen = self._step_row(0, u, vbat, float(self.v_filtered[0]))
        self.v_filtered = np.array([v])
        return ratio, seen

    def _step_row(self, i: int, u: Sequence[float], vbat: float, v_filtered: float
                  ) -> tuple[float, list[float], list[float]]:
        """Drone ``i`` on plain floats: (its new filtered voltage V, the four ratios, the four
        PWM the rotor map sees) for commands ``u`` at ``vbat`` V from filtered ``v_filtered``.

        The same operations in the same order as the batched path, so the same IEEE doubles
        (a test holds the two equal); a numpy call on a small array costs about a microsecond,
        a batched step of a few drones some twenty of them."""
        e = self.effects[i]
        v = v_filtered + float(self._alpha) * (vbat - v_filtered)
        ratio = compensate_one(u, v, e.compensation_curve) if e.compensation else [float(x) for x in u]
        scale = vbat / e.v_ref
        seen = [_clip_pwm(r * scale * t) if e.battery else _clip_pwm(r * t)
                for r, t in zip(ratio, e.motor_trim, strict=True)]
        if e.thrust_curve_k > 0.0:
            seen = self._through_curve_row(i, seen)
        return v, ratio, seen

    def _through_curve_row(self, i: int, seen: list[float]) -> list[float]:
        e = self.effects[i]
        kf = float(self._kf[i, 0])
        scale, const = float(self._map[0][i, 0]), float(self._map[1][i, 0])
        out: list[float] = []
        for s in seen:
            thrust = e.thrust_curve_k * _nanmax(_thrust_curve_one(s * e.v_ref / PWM_MAX), 0.0)
            pwm = (math.sqrt(thrust / kf) - const) / scale
            out.append(_nanmin(pwm, PWM_MAX) if s > 0.0 and pwm > 0.0 else 0.0)
        return out

    def _step_batch(self, u: np.ndarray, vbat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.v_filtered = self.v_filtered + self._alpha * (vbat - self.v_filtered)
        # (the uniform cases skip their np.where: this runs once per 1 ms step of a replay)
        if self._comp.all():
            ratio = compensate(u, self.v_filtered, self._curve)
        elif self._comp.any():
            ratio = np.where(self._comp[:, None], compensate(u, self.v_filtered, self._curve), u)
        else:
            ratio = u
        if self._battery.all():
            seen = ratio * (vbat / self._v_ref)[:, None]
        elif self._battery.any():
            seen = np.where(self._battery[:, None], ratio * (vbat / self._v_ref)[:, None], ratio)
        else:
            seen = ratio
        seen = np.minimum(np.maximum(seen * self._trim, 0.0), PWM_MAX)
        if self._curved.all():
            seen = self._through_curve(seen)
        elif self._curved.any():
            seen = np.where(self._curved[:, None], self._through_curve(seen), seen)
        return ratio, seen

    def _through_curve(self, seen: np.ndarray) -> np.ndarray:
        """The PWM (N, 4) at which each model's map gives k·thrust(v) for the motor voltage v
        that ``seen`` (at ``v_ref``) puts on the motor; a stopped motor stays stopped."""
        volts = seen * self._v_ref[:, None] / PWM_MAX
        thrust = self._k[:, None] * np.maximum(fw_thrust_curve(volts), 0.0)
        scale, const = self._map
        pwm = (np.sqrt(thrust / self._kf) - const) / scale
        # below the map's lowest rotor speed (its offset) the rotor stops: a thrust under ~2 % of hover
        return np.where((seen > 0.0) & (pwm > 0.0), np.minimum(pwm, PWM_MAX), 0.0)


def _nanmax(a: float, b: float) -> float:
    """``np.maximum`` on two floats: a NaN in ``a`` propagates."""
    return a if a >= b or a != a else b


def _nanmin(a: float, b: float) -> float:
    """``np.minimum`` on two floats: a NaN in ``a`` propagates."""
    return a if a <= b or a != a else b


def _clip_pwm(x: float) -> float:
    return _nanmin(_nanmax(x, 0.0), PWM_MAX)


def _thrust_curve_one(volts: float) -> float:
    c0, c1, c2, c3 = VMOTOR2THRUST
    return c0 + volts * (c1 + volts * (c2 + volts * c3))


def _motor_voltage_one(thrust_n: float) -> float:
    c0, c1, c2, c3 = VMOTOR2THRUST
    p = -c2 / (3.0 * c3)
    r = c1 / (3.0 * c3)
    q = p**3 + (c2 * c1 - 3.0 * c3 * (c0 - thrust_n)) / (6.0 * c3 * c3)
    qrp = math.sqrt(q * q + (r - p * p) ** 3)
    return math.cbrt(q + qrp) + math.cbrt(q - qrp) + p


def compensate_one(u: Sequence[float], v: float, curve: str) -> list[float]:
    """:func:`compensate` for one drone on plain floats: the four ratios for commands ``u`` at
    the filtered battery voltage ``v`` V, the same doubles as the batched function."""
    v_ok = v >= FW_VBAT_MIN
    vv = _nanmax(v, FW_VBAT_MIN)
    p = []
    for x in u:
        x = float(x)
        pos = _nanmax(x, 0.0)
        if curve == "cubic":
            thrust = pos / PWM_MAX * FW_THRUST_MAX_N
            c = PWM_MAX * _motor_voltage_one(_nanmax(thrust, FW_THRUST_MIN_N)) / vv
            y = c if thrust >= FW_THRUST_MIN_N and v_ok else 0.0
        else:
            t = pos / 65536.0 * FW_THRUST_FULL_G
            y = PWM_MAX * (FW_VOLTS_A * t * t + FW_VOLTS_B * t) / vv if v_ok else x
        p.append(y if x > 0.0 else 0.0)
    top = p[0]
    for y in p[1:]:
        top = _nanmax(top, y) if top == top else top
    excess = _nanmax(top - PWM_MAX, 0.0)
    return [_nanmin(_nanmax(y - excess, 0.0), PWM_MAX) for y in p]


def drag_force(vel: np.ndarray, mass: float, k: np.ndarray) -> np.ndarray:
    """Linear drag (N, 3), N: −m·k·v for velocities ``vel`` (N, 3) m/s, ``k`` (N,) s⁻¹."""
    return -mass * np.asarray(k, dtype=float)[:, None] * vel
