"""Firmware-unit conversions at the cflib boundary (SI and radians everywhere else).

The firmware logs ``stateEstimate.roll/pitch/yaw`` in degrees with the legacy inverted pitch
(positive pitch = nose up), and ``gyro.x/y/z`` in deg/s in the right-handed body frame.
Inside cfrl, attitude is ZYX Euler in radians, right-handed (positive pitch = nose down),
as :mod:`cfrl.telemetry` records it.
"""

from __future__ import annotations

import math

import numpy as np

ONBOARD_CLOCK_WRAP_MS = 1 << 24
"""cflib log packets carry a 24-bit millisecond timestamp; it wraps after ~4.7 h."""


def attitude_from_firmware(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """``stateEstimate`` roll, legacy pitch and yaw (degrees) to right-handed (roll, pitch,
    yaw) in radians."""
    return np.array([math.radians(roll_deg), -math.radians(pitch_deg), math.radians(yaw_deg)])


def rates_from_firmware(gx_dps: float, gy_dps: float, gz_dps: float) -> np.ndarray:
    """``gyro.x/y/z`` in deg/s to body rates in rad/s (same axes, no sign change)."""
    return np.radians(np.array([gx_dps, gy_dps, gz_dps], dtype=float))


def yaw_to_firmware(yaw_rad: float) -> float:
    """A yaw in rad as the degrees ``send_position_setpoint`` wants."""
    return math.degrees(yaw_rad)


def unwrap_onboard_ms(ms: np.ndarray) -> np.ndarray:
    """Undo the 24-bit wrap of a sequence of onboard timestamps (ms), keeping their order."""
    ms = np.asarray(ms, dtype=float)
    if ms.size < 2:
        return ms.copy()
    jumps = np.diff(ms) < -ONBOARD_CLOCK_WRAP_MS / 2
    return ms + ONBOARD_CLOCK_WRAP_MS * np.concatenate([[0], np.cumsum(jumps)])


def host_times(host_t: np.ndarray, onboard_ms: np.ndarray) -> np.ndarray:
    """Host times (s) of samples stamped onboard, free of the host's receive jitter.

    The smallest ``host receive time − onboard time`` over the samples is the onboard clock's
    offset plus the shortest link delay; adding it to each onboard stamp gives when the drone
    measured the sample, in host time, within that shortest delay.
    """
    host_t = np.asarray(host_t, dtype=float)
    if host_t.size == 0:
        return host_t.copy()
    ob = unwrap_onboard_ms(onboard_ms) / 1000.0
    return ob + float(np.min(host_t - ob))
