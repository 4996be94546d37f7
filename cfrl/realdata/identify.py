"""Identify the physical effects in a real flight from its data alone (no simulation).

Each function takes a :class:`~cfrl.realdata.flight.RealFlight` with motion-capture truth,
motor commands and battery voltage, and a judged mask (the manoeuvre, say), and fits one
effect by least squares, returning the fitted values and how much of the signal they explain.

The firmware facts used (crazyflie-firmware, ``motors.c`` and ``stabilizer.c``):

- The commanded motor thrust ``u`` (power distribution's output, 0–65535) is mapped as
  "65536 ⇔ 60 g" to a thrust ``t = 60·u/65536`` in grams; the voltage that thrust needs on the
  motor is ``volts(t) = −0.0006239·t² + 0.088·t`` (a fit to Bitcraze's thrust-stand table); the
  PWM ratio written to the motor is ``65535·volts(t)/V``, with ``V`` the battery voltage
  (low-pass filtered).  This is ``motorsCompensateBatteryVoltage``, applied to brushed motors
  when ``CONFIG_ENABLE_THRUST_BAT_COMPENSATED`` is set (a CF2.x default) and V ≥ 2 V.
- The compensated ratios are then capped: if the highest exceeds 65535, all four are lowered
  by the excess (``powerDistributionCap``), and the result is what ``motor.m1..m4`` log.

So a logged PWM ``P`` at battery voltage ``V`` puts ``P·V/65535`` volts on its motor, which is
what sets its thrust: inverting ``volts`` gives back the thrust the firmware asked for.  A
thrust model in ``P`` alone (the simulation's rotor-speed map) cannot see the battery; the
compensated model in ``P·V`` can.  :func:`thrust_fit` compares the two.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cfrl.errors import ConfigError
from cfrl.realdata.flight import RealFlight

GRAVITY = 9.81
PWM_MAX = 65535.0
FW_THRUST_FULL_G = 60.0
"""The firmware's thrust scale: a motor command of 65536 stands for 60 g (``motors.c``)."""
FW_VOLTS_A = -0.0006239
FW_VOLTS_B = 0.088
"""``volts(t) = A·t² + B·t``, motor voltage for thrust t in grams (``motors.c``)."""
V_REF = 4.2
"""Battery voltage at which a PWM map holds for the ``voltage_quadratic`` model, V (the same
``v_ref`` as :class:`cfrl.sim.effects.Effects`)."""
SMOOTH_S = 0.05
"""Accelerations are differences of the Vicon velocity averaged over this span, s: the
velocity is a Savitzky–Golay derivative already; 50 ms keeps the 5–10 Hz content of the
manoeuvres and removes the sample-to-sample noise."""


def fw_volts(thrust_g: np.ndarray) -> np.ndarray:
    """Motor voltage the firmware's curve gives for ``thrust_g`` (g), V."""
    t = np.asarray(thrust_g, dtype=float)
    return FW_VOLTS_A * t * t + FW_VOLTS_B * t


def fw_thrust_g(volts: np.ndarray) -> np.ndarray:
    """Inverse of :func:`fw_volts` on its rising branch (t ≤ 70.5 g, V ≤ 3.10): thrust in g
    for a motor voltage; voltages beyond the curve's top give its top."""
    v = np.asarray(volts, dtype=float)
    disc = np.clip(FW_VOLTS_B**2 + 4.0 * FW_VOLTS_A * v, 0.0, None)
    return (FW_VOLTS_B - np.sqrt(disc)) / (-2.0 * FW_VOLTS_A)


def commanded_from_logged(pwm: np.ndarray, vbat: np.ndarray) -> np.ndarray:
    """The firmware's thrust command ``u`` (0–65536 ⇔ 0–60 g) that a logged, battery-
    compensated PWM ``pwm`` (…, 4) at battery voltage ``vbat`` (…,) V corresponds to."""
    volts = np.asarray(pwm, dtype=float) / PWM_MAX * np.asarray(vbat, dtype=float)[..., None]
    return fw_thrust_g(volts) / FW_THRUST_FULL_G * 65536.0


def logged_from_commanded(u: np.ndarray, vbat: np.ndarray) -> np.ndarray:
    """The compensated PWM the firmware writes for command ``u`` (…, 4) at ``vbat`` V, before
    the cap (may exceed 65535)."""
    t = np.asarray(u, dtype=float) / 65536.0 * FW_THRUST_FULL_G
    return PWM_MAX * fw_volts(t) / np.asarray(vbat, dtype=float)[..., None]


def _need(flight: RealFlight) -> tuple[np.ndarray, np.ndarray]:
    if flight.motors is None or flight.vbat is None:
        raise ConfigError(f"{flight.name}: identification needs motor commands and battery voltage")
    return flight.motors, flight.vbat


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x
    k = np.ones(n) / n
    return np.stack([np.convolve(x[:, i], k, mode="same") for i in range(x.shape[1])], axis=1)


def acceleration(flight: RealFlight) -> np.ndarray:
    """World-frame acceleration (T, 3) m/s² from the truth velocity (see :data:`SMOOTH_S`)."""
    dt = float(np.median(np.diff(flight.t)))
    v = _smooth(flight.truth.vel, max(1, int(round(SMOOTH_S / dt))))
    return np.gradient(v, flight.t, axis=0)


def body_z(quat: np.ndarray) -> np.ndarray:
    """The body z axis in the world frame (T, 3) for quaternions x, y, z, w."""
    x, y, z, w = quat.T
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)


def specific_thrust(flight: RealFlight) -> np.ndarray:
    """Rotor thrust per unit mass along body z (T,), m/s²: (a + g ẑ) · body z."""
    a = acceleration(flight)
    a[:, 2] += GRAVITY
    return np.einsum("ij,ij->i", a, body_z(flight.truth.quat))


def _shift(x: np.ndarray, k: int) -> np.ndarray:
    """``x`` delayed by ``k`` samples (x[i - k] at i), ends held."""
    if k == 0:
        return x
    idx = np.clip(np.arange(len(x)) - k, 0, len(x) - 1)
    return x[idx]


def _fit_through_origin(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(gain, R²) of y ≈ gain·x."""
    gain = float(np.dot(x, y) / np.dot(x, x))
    res = y - gain * x
    r2 = 1.0 - float(np.sum(res**2) / np.sum((y - y.mean()) ** 2))
    return gain, r2


@dataclass(frozen=True)
class ThrustFit:
    """Specific thrust ≈ gain · feature, for the ``model`` named, over the judged samples:
    ``gain``, ``r2``, the residual's correlation with battery voltage ``corr_vbat`` (a thrust
    model that misses the battery leaves one) and the onboard streams' lag ``lag_s``."""

    model: str
    gain: float
    r2: float
    corr_vbat: float
    rms_residual: float
    lag_s: float

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def thrust_features(flight: RealFlight,
                    cf_pwm2rpm: tuple[float, float] = (0.2685, 4070.3)) -> dict[str, np.ndarray]:
    """Per-sample thrust features (T,) of the candidate thrust models:

    - ``pwm_quadratic``: Σ (scale·P + const)², the simulation's rotor-speed map in the logged
      PWM alone (the battery invisible);
    - ``voltage_quadratic``: the same map in the motor voltage, P·V/``V_REF`` for P (rotor
      speed follows the voltage on the motor: the battery effect of :mod:`cfrl.sim.effects`);
    - ``compensated``: Σ u, the firmware's command recovered from P·V through its own curve
      (linear in thrust, if the curve held for this drone);
    - ``stand_cubic``: Σ thrust(P·V/65535), the 2025.12 firmware's thrust-stand cubic of the
      motor voltage (the ``thrust_curve`` effect of :mod:`cfrl.sim.effects`).
    """
    from cfrl.sim.effects import fw_thrust_curve

    motors, vbat = _need(flight)
    rpm = np.where(motors > 0, cf_pwm2rpm[0] * motors + cf_pwm2rpm[1], 0.0)
    rpm_v = np.where(motors > 0, cf_pwm2rpm[0] * motors * vbat[:, None] / V_REF + cf_pwm2rpm[1], 0.0)
    stand = np.where(motors > 0, np.clip(fw_thrust_curve(motors * vbat[:, None] / PWM_MAX), 0.0, None), 0.0)
    return {"pwm_quadratic": np.sum(rpm**2, axis=1), "voltage_quadratic": np.sum(rpm_v**2, axis=1),
            "compensated": np.sum(commanded_from_logged(motors, vbat), axis=1),
            "stand_cubic": np.sum(stand, axis=1)}


def compensation_check(flight: RealFlight, mask: np.ndarray) -> dict[str, float]:
    """How well the firmware's battery compensation predicts the logged motor commands from
    the PID's logged thrust command (``controller.cmd_thrust``) and the battery voltage, over
    ``mask``: RMS of (mean of the four logged PWM − the compensated command, capped), for the
    quadratic and (``rms_compensated_cubic``) the 2025.12 cubic curve, and of (mean logged PWM
    − the uncompensated command), in PWM counts.  The four motors' roll,
    pitch and yaw parts cancel in their mean."""
    motors, vbat = _need(flight)
    if "controller.cmd_thrust" not in flight.raw:
        raise ConfigError(f"{flight.name}: no controller.cmd_thrust (a PID flight logs it)")
    from cfrl.sim.effects import FW_THRUST_MAX_N, fw_motor_voltage

    cmd = flight.raw["controller.cmd_thrust"][mask]
    mean = motors[mask].mean(axis=1)
    pred = np.minimum(logged_from_commanded(cmd[:, None], vbat[mask])[:, 0], PWM_MAX)
    cubic = np.minimum(PWM_MAX * fw_motor_voltage(cmd / PWM_MAX * FW_THRUST_MAX_N) / vbat[mask], PWM_MAX)
    return {"rms_compensated": float(np.sqrt(np.mean((mean - pred) ** 2))),
            "rms_compensated_cubic": float(np.sqrt(np.mean((mean - cubic) ** 2))),
            "rms_uncompensated": float(np.sqrt(np.mean((mean - cmd) ** 2))),
            "mean_pwm": float(mean.mean()), "mean_cmd_thrust": float(cmd.mean()),
            "mean_vbat": float(vbat[mask].mean())}


def thrust_fit(flight: RealFlight, mask: np.ndarray, model: str, max_lag: int = 8) -> ThrustFit:
    """Fit ``specific thrust ≈ gain · feature`` (:func:`thrust_features`) over ``mask``, with
    the onboard streams shifted by the whole-sample lag (0..max_lag) that fits best."""
    feats = thrust_features(flight)
    if model not in feats:
        raise ConfigError(f"unknown thrust model {model!r}; choose {', '.join(feats)}")
    y = specific_thrust(flight)[mask]
    dt = float(np.median(np.diff(flight.t)))
    best: tuple[float, int, float] | None = None
    for k in range(max_lag + 1):
        x = _shift(feats[model], k)[mask]
        g, r2 = _fit_through_origin(x, y)
        if best is None or r2 > best[0]:
            best = (r2, k, g)
    assert best is not None
    r2, k, g = best
    x = _shift(feats[model], k)[mask]
    res = y - g * x
    v = _shift(flight.vbat, k)[mask]  # type: ignore[index]
    corr = float(np.corrcoef(res, v)[0, 1]) if np.std(v) > 0 else 0.0
    return ThrustFit(model=model, gain=g, r2=r2, corr_vbat=corr,
                     rms_residual=float(np.sqrt(np.mean(res**2))), lag_s=k * dt)


@dataclass(frozen=True)
class DragFit:
    """Horizontal acceleration not explained by the tilted thrust ≈ −k·v: ``k`` s⁻¹, ``r2``,
    the residual's RMS before and after, m/s²."""

    k: float
    r2: float
    rms_before: float
    rms_after: float

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def drag_fit(flight: RealFlight, mask: np.ndarray) -> DragFit:
    """Fit the linear drag ``−k·v`` to the horizontal acceleration left after the thrust
    (specific thrust along the measured body z) is taken out."""
    a = acceleration(flight)
    a[:, 2] += GRAVITY
    z = body_z(flight.truth.quat)
    thrust = np.einsum("ij,ij->i", a, z)
    resid = (a - thrust[:, None] * z)[mask, :2].ravel()
    v = flight.truth.vel[mask, :2].ravel()
    neg_k, r2 = _fit_through_origin(v, resid)
    after = resid - neg_k * v
    return DragFit(k=-neg_k, r2=r2, rms_before=float(np.sqrt(np.mean(resid**2))),
                   rms_after=float(np.sqrt(np.mean(after**2))))


def motor_trim(flight: RealFlight, mask: np.ndarray) -> list[float]:
    """Each motor's mean thrust command over ``mask`` relative to the four's mean: the real
    drone's attitude integrators hold a weaker motor higher, so its efficiency is the inverse."""
    motors, vbat = _need(flight)
    u = commanded_from_logged(motors, vbat)[mask]
    mean = u.mean(axis=0)
    return (mean / mean.mean()).tolist()


def saturation(flight: RealFlight, mask: np.ndarray) -> dict[str, Any]:
    """How often a motor sat at the 65535 cap over ``mask``: the fraction of samples with any
    motor there, and per motor."""
    motors, _ = _need(flight)
    at = motors[mask] >= PWM_MAX - 0.5
    return {"any": float(np.mean(np.any(at, axis=1))), "per_motor": np.mean(at, axis=0).tolist()}


@dataclass(frozen=True)
class BatteryFit:
    """Loaded voltage ≈ ``v_rest`` − ``r_load`` · (Σu / 4·65536) + ``drop_per_s`` · t: the
    battery at rest (the idle samples before take-off), its sag under load (V per unit of mean
    command) and its discharge over the flight, with ``r2``."""

    v_rest: float
    r_load: float
    drop_per_s: float
    r2: float

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def battery_fit(flight: RealFlight, mask: np.ndarray) -> BatteryFit:
    """Fit the loaded battery voltage over ``mask`` (see :class:`BatteryFit`)."""
    motors, vbat = _need(flight)
    first, _ = flight.setpoint.window
    v_rest = float(np.mean(vbat[:max(first, 1)]))
    load = np.sum(commanded_from_logged(motors, vbat), axis=1)[mask] / (4 * 65536.0)
    t = flight.t[mask] - flight.t[mask][0]
    y = v_rest - vbat[mask]
    x = np.stack([load, -t], axis=1)
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    res = y - x @ coef
    r2 = 1.0 - float(np.sum(res**2) / np.sum((y - y.mean()) ** 2))
    return BatteryFit(v_rest=v_rest, r_load=float(coef[0]), drop_per_s=-float(coef[1]), r2=r2)


def tracking_lag(t: np.ndarray, pos: np.ndarray, ref: np.ndarray, mask: np.ndarray,
                 max_s: float = 1.2) -> float:
    """How far ``pos`` (T, 3) trails ``ref`` in x–y over ``mask``, s: the delay of the
    reference that best matches the path (whole samples)."""
    dt = float(np.median(np.diff(t)))
    idx = np.flatnonzero(mask)
    best_k, best = 0, np.inf
    for k in range(int(max_s / dt) + 1):
        j = np.clip(idx - k, 0, len(t) - 1)
        e = float(np.mean(np.sum((pos[idx, :2] - ref[j, :2]) ** 2, axis=1)))
        if e < best:
            best_k, best = k, e
    return best_k * dt


@dataclass(frozen=True)
class ThrustCurveFit:
    """Specific thrust ≈ ``k_per_kg`` · Σ thrust(vᵢ), the firmware's thrust-stand cubic
    (:func:`cfrl.sim.effects.fw_thrust_curve`) of each motor's voltage vᵢ = PWMᵢ·V/65535: the
    drone's rotors as a multiple of Bitcraze's stand per kg of drone, over the judged samples,
    with ``r2`` and the onboard streams' lag ``lag_s``.  ``k`` for a model of mass m is
    ``k_per_kg · m``."""

    k_per_kg: float
    r2: float
    lag_s: float

    def k(self, mass: float) -> float:
        return self.k_per_kg * mass

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def thrust_curve_fit(flight: RealFlight, mask: np.ndarray, max_lag: int = 8) -> ThrustCurveFit:
    """Fit the thrust-curve scale (:class:`ThrustCurveFit`) by least squares through the
    origin, the onboard streams shifted by the whole-sample lag (0..max_lag) that fits best."""
    from cfrl.sim.effects import fw_thrust_curve

    motors, vbat = _need(flight)
    volts = motors * vbat[:, None] / PWM_MAX
    feat = np.sum(np.where(motors > 0, np.clip(fw_thrust_curve(volts), 0.0, None), 0.0), axis=1)
    y = specific_thrust(flight)[mask]
    dt = float(np.median(np.diff(flight.t)))
    best: tuple[float, int, float] | None = None
    for k in range(max_lag + 1):
        g, r2 = _fit_through_origin(_shift(feat, k)[mask], y)
        if best is None or r2 > best[0]:
            best = (r2, k, g)
    assert best is not None
    r2, k, g = best
    return ThrustCurveFit(k_per_kg=g, r2=r2, lag_s=k * dt)
