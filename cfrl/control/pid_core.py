"""A port of the firmware's PID regulator (``src/utils/src/pid.c``).

Conventions kept from the firmware:

- the derivative acts on the measurement, not the error (no derivative kick on a setpoint
  change): ``deriv = -(measured - prevMeasured) / dt``, optionally through a second-order
  low-pass (``lpf2p``) filter, and a NaN derivative is replaced by 0;
- the integrator is updated before it is used and clamped to ``±iLimit`` unless that is 0;
- the feed-forward term is ``kff · desired``;
- the total output is clamped to ``±outputLimit`` unless that is 0;
- for a yaw angle the error and the measurement change are wrapped into ±180°.

Built without ``CONFIG_CONTROLLER_PID_FILTER_ALL`` (the firmware's default), so the filter
acts on the D term only.  Arithmetic is in double precision where the firmware uses float32;
results agree to float32 rounding.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from cfrl.control.filters import Lpf2p

DEFAULT_PID_INTEGRATION_LIMIT = 5000.0
"""``iLimit`` that ``pidInit`` sets (units of the integrated error)."""
DEFAULT_PID_OUTPUT_LIMIT = 0.0
"""``outputLimit`` that ``pidInit`` sets; 0 means no limit."""


@dataclass
class PidGains:
    """The four tunable gains of one PID axis (units: output per unit of error)."""

    kp: float
    ki: float
    kd: float
    kff: float = 0.0


_FLOAT32 = struct.Struct("<f")


def f32(value: float) -> float:
    """``value`` rounded to the nearest float32, as a C ``float`` stores it (±inf beyond
    float32's range, NaN kept)."""
    try:
        return _FLOAT32.unpack(_FLOAT32.pack(value))[0]
    except OverflowError:  # finite but beyond ±FLT_MAX: the C conversion gives ±inf
        return math.copysign(math.inf, value)


def constrain(value: float, low: float, high: float) -> float:
    """``constrain`` in ``num.c``: clamp ``value`` into [low, high]."""
    return min(max(value, low), high)


def _wrap_180(angle_deg: float) -> float:
    # pid.c wraps once, not with a loop: an error of more than 540° is not fully wrapped
    if angle_deg > 180.0:
        return angle_deg - 360.0
    if angle_deg < -180.0:
        return angle_deg + 360.0
    return angle_deg


@dataclass
class PidObject:
    """``PidObject``: gains, limits and memory of one PID axis.

    ``gains`` is shared by reference with the controller's parameter set, as the firmware's
    parameters point straight at ``pid.kp`` & co: a changed gain acts on the next update.
    ``dt`` is the fixed update period, s.
    """

    gains: PidGains
    dt: float
    i_limit: float = DEFAULT_PID_INTEGRATION_LIMIT
    output_limit: float = DEFAULT_PID_OUTPUT_LIMIT
    enable_d_filter: bool = False
    d_filter: Lpf2p | None = None
    desired: float = 0.0
    error: float = 0.0
    prev_measured: float = 0.0
    integ: float = 0.0
    deriv: float = 0.0
    out_p: float = 0.0
    out_i: float = 0.0
    out_d: float = 0.0
    out_ff: float = 0.0

    def init(self, desired: float, dt: float, sampling_hz: float, cutoff_hz: float,
             enable_d_filter: bool) -> None:
        """``pidInit``: memory to zero, default limits, D filter set up when enabled."""
        self.error = 0.0
        self.prev_measured = 0.0
        self.integ = 0.0
        self.deriv = 0.0
        self.desired = desired
        self.i_limit = DEFAULT_PID_INTEGRATION_LIMIT
        self.output_limit = DEFAULT_PID_OUTPUT_LIMIT
        self.dt = dt
        self.filter_reset(sampling_hz, cutoff_hz, enable_d_filter)

    def filter_reset(self, sampling_hz: float, cutoff_hz: float, enable_d_filter: bool) -> None:
        """``filterReset``: a fresh (zero-state) D filter when enabled, else leave it be."""
        self.enable_d_filter = enable_d_filter
        # lpf2pInit returns early for a non-positive cut-off; the caller validates it
        if enable_d_filter and cutoff_hz > 0.0:
            self.d_filter = Lpf2p(sample_hz=sampling_hz, cutoff_hz=cutoff_hz)

    def reset(self, actual: float) -> None:
        """``pidReset``: clear error, integral and derivative; the next D uses ``actual``."""
        self.error = 0.0
        self.prev_measured = actual
        self.integ = 0.0
        self.deriv = 0.0

    def update(self, measured: float, is_yaw_angle: bool = False) -> float:
        """``pidUpdate``: one step towards ``desired``; returns the (clamped) output."""
        g = self.gains
        self.error = self.desired - measured
        if is_yaw_angle:
            self.error = _wrap_180(self.error)
        self.out_p = g.kp * self.error
        output = self.out_p

        delta = -(measured - self.prev_measured)
        if is_yaw_angle:
            delta = _wrap_180(delta)
        if self.enable_d_filter and self.d_filter is not None:
            self.deriv = self.d_filter.apply(delta / self.dt)
        else:
            self.deriv = delta / self.dt
        if math.isnan(self.deriv):
            self.deriv = 0.0
        self.out_d = g.kd * self.deriv
        output += self.out_d

        self.integ += self.error * self.dt
        if self.i_limit != 0.0:
            self.integ = constrain(self.integ, -self.i_limit, self.i_limit)
        self.out_i = g.ki * self.integ
        output += self.out_i

        self.out_ff = g.kff * self.desired
        output += self.out_ff

        if self.output_limit != 0.0:
            output = constrain(output, -self.output_limit, self.output_limit)
        self.prev_measured = measured
        return output
