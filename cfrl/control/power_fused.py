"""The firmware's power distribution for one drone inside compiled (numba) loops.

:func:`power` is :func:`cfrl.control.power.power_distribution` for one drone, its float32
partial sums, truncations and cap included, with numpy's NaN and inf semantics (``fmax`` is
``np.maximum``, ``ftrunc`` is ``np.trunc``), so a compiled loop gives the PWM the numpy path
gives, count for count.  The closed-loop kernel (:mod:`cfrl.sim.fused`) and the compiled PID
(:mod:`cfrl.control.pid_fused`) both call it.
"""

from __future__ import annotations

import math

import numpy as np

from cfrl.control.jit import njit


@njit(cache=True, inline="always")
def fmax(a: float, b: float) -> float:
    """np.maximum: NaN if either is NaN."""
    if a > b or a != a:
        return a
    return b


@njit(cache=True, inline="always")
def ftrunc(x: float) -> float:
    # np.trunc on a float: toward zero, NaN and inf kept
    if not math.isfinite(x):
        return x
    return float(math.trunc(x))


@njit(cache=True, inline="always")
def power(i: int, thrust: float, roll: float, pitch: float, yaw: float, pwm: np.ndarray) -> None:
    r = ftrunc(roll / 2.0)
    p = ftrunc(pitch / 2.0)
    t, rr, pp, yy = np.float32(thrust), np.float32(r), np.float32(p), np.float32(yaw)
    m1 = ftrunc(np.float64(t - rr + pp + yy))
    m2 = ftrunc(np.float64(t - rr - pp - yy))
    m3 = ftrunc(np.float64(t + rr - pp + yy))
    m4 = ftrunc(np.float64(t + rr + pp - yy))
    highest = fmax(fmax(m1, m2), fmax(m3, m4))
    reduction = fmax(highest - 65535.0, 0.0)
    pwm[i, 0] = fmax(m1 - reduction, 0.0)
    pwm[i, 1] = fmax(m2 - reduction, 0.0)
    pwm[i, 2] = fmax(m3 - reduction, 0.0)
    pwm[i, 3] = fmax(m4 - reduction, 0.0)
