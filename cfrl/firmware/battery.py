"""A 1-cell LiPo (the CF2.1's 250 mAh battery) whose voltage sags with load and flight time.

Terminal voltage = open-circuit voltage of the state of charge − current × internal
resistance; the current is a small electronics draw plus a motor draw that grows with PWM
(about 2 A at hover for four motors), so ``pm.vbat`` drops by a few tenths of a volt when the
motors spin up and keeps falling as charge is used.  ``pm.state`` follows ``pm_stm32f4.c``:
0 on battery, 3 low power once under ``pm.lowVoltage`` for 5 s, 4 shut down once under
``pm.criticalLowVoltage`` for 5 s (the simulated drone then cuts its motors).

A named model with an identified battery (``Effects.battery``, fit to the real flights:
:mod:`cfrl.sim.effects`) gives its :class:`LoadLaw`: the terminal voltage is then the one
battery law every fast path flies (:meth:`cfrl.sim.effects.Actuator.battery_model`): rest
voltage, less ``r_load`` per unit of mean motor command, less ``drop_per_s`` per second the
motors have run; the charge still counts down for ``pm.batteryLevel``.  The charge-based cell
stays for an airframe without an identified battery (the report's CF2X, whose fast paths fly
no battery at all): the twin still needs a voltage for its ``pm`` logs, the supervisor's
low-battery states and a flight's battery check.
SI units: V, A, s; charge in A·s.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

from cfrl.sim.effects import Effects

# open-circuit voltage of a LiPo cell against state of charge (0 empty … 1 full)
_SOC = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
_OCV = (3.30, 3.50, 3.60, 3.68, 3.73, 3.77, 3.81, 3.86, 3.92, 4.00, 4.09, 4.20)

STATE_BATTERY = 0
STATE_LOW_POWER = 3
STATE_SHUTDOWN = 4
LOW_DURATION_S = 5.0


def ocv(soc: float) -> float:
    """Open-circuit voltage (V) at state of charge ``soc`` (0–1)."""
    soc = min(max(soc, 0.0), 1.0)
    i = min(max(bisect.bisect_right(_SOC, soc) - 1, 0), len(_SOC) - 2)
    f = (soc - _SOC[i]) / (_SOC[i + 1] - _SOC[i])
    return _OCV[i] + f * (_OCV[i + 1] - _OCV[i])


def soc_for(voltage: float) -> float:
    """State of charge whose open-circuit voltage is ``voltage`` (V), clamped to 0–1."""
    if voltage <= _OCV[0]:
        return 0.0
    if voltage >= _OCV[-1]:
        return 1.0
    i = bisect.bisect_right(_OCV, voltage) - 1
    f = (voltage - _OCV[i]) / (_OCV[i + 1] - _OCV[i])
    return _SOC[i] + f * (_SOC[i + 1] - _SOC[i])


@dataclass
class BatteryModel:
    """Cell constants: capacity A·s, internal resistance Ω, currents A."""

    capacity_as: float = 0.25 * 3600.0
    resistance: float = 0.12
    idle_current: float = 0.12
    motor_current_full: float = 1.2
    """Current of one motor at full PWM, A (it scales with PWM^1.5)."""


@dataclass(frozen=True)
class LoadLaw:
    """An identified battery's voltage law (:class:`cfrl.sim.effects.Effects`): ``r_load`` V
    per unit of mean motor command (PWM/65536), ``drop_per_s`` V per second of motors running."""

    r_load: float
    drop_per_s: float


class Battery:
    """Charge, terminal voltage and power-management state of one battery (``law``: the
    identified voltage law of the drone's model, see the module)."""

    def __init__(self, initial_voltage: float = 4.1, model: BatteryModel | None = None,
                 law: LoadLaw | None = None) -> None:
        self.model = model or BatteryModel()
        self.law = law
        self.rest_voltage = initial_voltage
        self.run_s = 0.0
        """Seconds the motors have run (the identified law's discharge)."""
        self.soc = soc_for(initial_voltage)
        self.current = self.model.idle_current
        self.vbat = initial_voltage if law is not None \
            else ocv(self.soc) - self.current * self.model.resistance
        self.state = STATE_BATTERY
        self.low_voltage = 3.2
        self.critical_voltage = 3.0
        self._low_s = 0.0
        self._critical_s = 0.0

    def step(self, pwm: tuple[float, float, float, float], dt: float) -> None:
        """Draw the current of motors at ``pwm`` (0–65535 each) for ``dt`` s."""
        m = self.model
        motors = sum(m.motor_current_full * (max(p, 0.0) / 65535.0) ** 1.5 for p in pwm)
        self.current = m.idle_current + motors
        self.soc = max(self.soc - self.current * dt / m.capacity_as, 0.0)
        if self.law is None:
            self.vbat = max(ocv(self.soc) - self.current * m.resistance, 0.0)
        else:
            if any(p > 0.0 for p in pwm):
                self.run_s += dt
            # as Actuator.battery_model: the mean command over 65536, negative ones as 0
            load = sum(max(p, 0.0) for p in pwm) / 4.0 / 65536.0
            sag = self.law.r_load * load + self.law.drop_per_s * self.run_s
            self.vbat = max(self.rest_voltage - sag, 0.0)
        self._low_s = self._low_s + dt if self.vbat < self.low_voltage else 0.0
        self._critical_s = self._critical_s + dt if self.vbat < self.critical_voltage else 0.0
        if self._critical_s > LOW_DURATION_S:
            self.state = STATE_SHUTDOWN
        elif self.state != STATE_SHUTDOWN and self._low_s > LOW_DURATION_S:
            self.state = STATE_LOW_POWER

    @property
    def level_percent(self) -> int:
        """``pm.batteryLevel``: charge estimated from the voltage, %."""
        return int(round(100.0 * soc_for(self.vbat)))


DEFAULT_VBAT = 4.1
"""The rest voltage of a drone with no identified battery (a charged cell), V."""


def battery_for(effects: Effects, initial_voltage: float | None = None) -> Battery:
    """The simulated drone's battery: with an identified battery among the model's effects
    its :class:`LoadLaw`, resting at ``initial_voltage`` V (the URI's ``vbat``) or, when that
    is None, at the law's own ``v_rest``; else the charge-based cell at ``initial_voltage``
    (default :data:`DEFAULT_VBAT`)."""
    if effects.battery:
        rest = effects.v_rest if initial_voltage is None else initial_voltage
        return Battery(rest, law=LoadLaw(effects.r_load, effects.drop_per_s))
    return Battery(DEFAULT_VBAT if initial_voltage is None else initial_voltage)
