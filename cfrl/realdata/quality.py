"""What a real flight's data say about itself: which controller flew, whether the file is
sound, and which part of it is the manoeuvre.

Three questions a file name cannot answer reliably:

- **The controller.**  The firmware logs ``controller.*`` (``controller.cmd_thrust``,
  ``controller.roll``, ``controller.pitch``, ``controller.yaw``) from the PID controller's
  outputs; when the Mellinger controller flies, the PID does not run and those outputs stay
  at zero (the shared README says so for ``nanobench_B9_trefoil_fast_rep12``; its
  ``controller.yaw`` holds one stale non-zero value, so only thrust, roll and pitch are used).
  A PID flight has ``controller.cmd_thrust`` > 0 whenever its motors turn.
- **Soundness.**  A motor command above 65 535 cannot come from the firmware (``motor.m*`` are
  16-bit PWM ratios), nor can a setpoint metres away from where the drone flew (the setpoint
  logged is the one the controller tracked); such a file is corrupt.  A recording that ends
  with the drone in the air misses its landing: usable, but flagged.
- **The manoeuvre.**  Each flight is idle, take-off, hover, manoeuvre, hover, landing, idle.
  The take-off and landing are the same few seconds in every flight and dominate z; the
  manoeuvre is what a trajectory is about.  It runs from the end of the first hover (the
  setpoint held still) after take-off to the start of the last hover before landing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cfrl.errors import ConfigError
from cfrl.realdata.flight import RealFlight, SetpointStream

PWM_MAX = 65535
"""The firmware's motor commands are uint16 ratios (``motor.m1..m4``)."""
SETPOINT_FAR_M = 2.0
"""A setpoint this far from the drone is not one it flew: the real flights here trail their
setpoint by at most ~0.3 m at 1 m/s; ~7x that margin leaves room for aggressive flights."""
AIRBORNE_M = 0.10
"""At the last sample, this much above where it stood before take-off is still flying (m);
the resting drone's height varies by millimetres between take-off and landing spots."""
HOLD_S = 0.3
"""A hover: the setpoint stays within :data:`HOLD_SPAN_M` for at least this long (s)."""
HOLD_SPAN_M = 0.01
"""The setpoint's span over a hover, m (the planners here move ≥ 5 mm per 10 ms sample)."""
WINDOWS = ("manoeuvre", "flight")
"""Named judged windows: the manoeuvre (default) and the whole flight (active setpoints)."""


@dataclass(frozen=True)
class FlightIssue:
    """Something wrong with a flight file: ``code``, ``severity`` (``corrupt`` or ``warning``)
    and a sentence for the user."""

    code: str
    severity: str
    message: str

    def to_dict(self) -> dict[str, str]:
        return {"code": self.code, "severity": self.severity, "message": self.message}


def controller_from_data(flight: RealFlight) -> str | None:
    """``pid`` or ``mellinger`` as the PID's logged outputs tell, None when the file has no
    ``controller.cmd_thrust`` or the motors never turned (see the module notes)."""
    raw = flight.raw
    if "controller.cmd_thrust" not in raw:
        return None
    running = flight.setpoint.active.copy()
    if flight.motors is not None:
        running &= np.any(flight.motors > 0.0, axis=1)
    if not running.any():
        return None
    outs = [raw[k][running] for k in ("controller.cmd_thrust", "controller.roll", "controller.pitch")
            if k in raw]
    return "mellinger" if all(np.all(o == 0.0) for o in outs) else "pid"


def annotate_controller(flight: RealFlight) -> None:
    """Set ``metadata["controller_hint"]`` from the data where they tell (``controller_from``
    says ``data``), else keep the parser's guess (``controller_from``: ``file name``)."""
    c = controller_from_data(flight)
    if c is not None:
        flight.metadata["controller_hint"] = c
        flight.metadata["controller_from"] = "data"
    elif flight.metadata.get("controller_hint"):
        flight.metadata.setdefault("controller_from", "file name")


def check_flight(flight: RealFlight) -> list[FlightIssue]:
    """The issues of ``flight`` (empty when it looks sound)."""
    issues: list[FlightIssue] = []
    if flight.motors is not None and len(flight.motors):
        top = float(np.max(flight.motors))
        if top > PWM_MAX or float(np.min(flight.motors)) < 0.0:
            issues.append(FlightIssue("motor_out_of_range", "corrupt",
                                      f"motor commands reach {top:.0f}, outside the firmware's 0–{PWM_MAX}"))
    sp = flight.setpoint
    m = sp.active
    if m.any():
        d = np.linalg.norm(sp.pos[m] - flight.truth.pos[m], axis=1)
        i = int(np.argmax(d))
        if d[i] > SETPOINT_FAR_M:
            issues.append(FlightIssue(
                "setpoint_far", "corrupt",
                f"the setpoint is {d[i]:.1f} m from the drone at t = {float(flight.t[m][i]):.1f} s "
                f"(setpoint {np.round(sp.pos[m][i], 2).tolist()} m): not a setpoint it flew"))
        lifted = _lifted_at_end(flight)
        if ends_in_air(flight):
            issues.append(FlightIssue(
                "ends_in_air", "warning",
                f"the recording ends with the drone {lifted:.2f} m above its take-off height"
                + (" and a setpoint still active" if sp.active[-1] else "")
                + ": the landing is missing"))
    return issues


def _lifted_at_end(flight: RealFlight) -> float:
    """Height of the last sample above where the drone stood before take-off, m."""
    return float(flight.truth.pos[-1, 2] - flight.rest_position()[2])


def ends_in_air(flight: RealFlight) -> bool:
    """Whether the recording ends with the drone still flying: a setpoint active at the last
    sample, or the drone more than :data:`AIRBORNE_M` above its take-off height."""
    return bool(flight.setpoint.active[-1]) or _lifted_at_end(flight) > AIRBORNE_M


def corrupt(issues: list[FlightIssue]) -> list[FlightIssue]:
    """The issues that make a flight unusable."""
    return [i for i in issues if i.severity == "corrupt"]


def _holds(stream: SetpointStream, first: int, stop: int) -> list[tuple[int, int]]:
    """Runs [a, b) of active samples over which the setpoint stays within HOLD_SPAN_M for at
    least HOLD_S."""
    t, pos = stream.t, stream.pos
    runs: list[tuple[int, int]] = []
    a = first
    while a < stop:
        b = a + 1
        lo, hi = pos[a].copy(), pos[a].copy()
        while b < stop:
            lo2, hi2 = np.minimum(lo, pos[b]), np.maximum(hi, pos[b])
            if np.any(hi2 - lo2 > HOLD_SPAN_M):
                break
            lo, hi = lo2, hi2
            b += 1
        if t[b - 1] - t[a] >= HOLD_S:
            runs.append((a, b))
            a = b
        else:
            a += 1
    return runs


def manoeuvre_window(stream: SetpointStream) -> tuple[int, int]:
    """:func:`find_manoeuvre`, or the whole active window where it finds none."""
    found = find_manoeuvre(stream)
    return stream.window if found is None else found


def find_manoeuvre(stream: SetpointStream) -> tuple[int, int] | None:
    """First and one-past-last index of the manoeuvre: from the end of the first hover after
    take-off to the start of the last hover before landing.  Hovers are airborne holds (the
    setpoint at least :data:`AIRBORNE_M` above its lowest active value; holds on the floor
    before the motors start or after touch-down do not count); holds a sample or two apart are
    one hover (the planner creeps into its target).  None when the setpoints show no two such
    hovers (a flight without take-off or landing, e.g. one that ends in the air)."""
    first, stop = stream.window
    floor = float(np.min(stream.pos[first:stop, 2]))
    runs = [r for r in _holds(stream, first, stop) if stream.pos[r[0], 2] > floor + AIRBORNE_M]
    groups: list[list[int]] = []
    for a, b in runs:
        if groups and a - groups[-1][1] <= 2:
            groups[-1][1] = b
        else:
            groups.append([a, b])
    if len(groups) < 2:
        return None
    start, end = groups[0][1] - 1, groups[-1][0] + 1
    return (start, end) if end - start >= 2 else None


@dataclass(frozen=True)
class Window:
    """The samples a comparison is judged over: ``mask`` (T,), ``name`` (the window actually
    judged) and ``span_s``; ``requested`` the window asked for (``name`` when empty) and
    ``warning`` why the two differ (None when they do not)."""

    name: str
    mask: np.ndarray
    span_s: tuple[float, float]
    requested: str = ""
    warning: str | None = None

    def to_dict(self) -> dict[str, object]:
        return {"name": self.name, "requested": self.requested or self.name, "span_s": list(self.span_s),
                "samples": int(self.mask.sum()), "warning": self.warning}


def judged_window(flight: RealFlight, spec: str = "manoeuvre") -> Window:
    """The judged window: ``manoeuvre`` (default), ``flight`` (every active setpoint) or
    ``A:B`` (seconds since the flight's first sample, within the active setpoints).  Where no
    manoeuvre is found (:func:`find_manoeuvre`) ``manoeuvre`` judges the whole flight: the
    window is then named ``flight`` and carries a ``warning`` saying why."""
    sp = flight.setpoint
    t = flight.t
    name, warning = spec, None
    if spec == "manoeuvre":
        found = find_manoeuvre(sp)
        if found is None:
            name = "flight"
            why = ("the flight ends in the air" if ends_in_air(flight) else
                   "the setpoints show no hover after take-off and before landing")
            warning = (f"{why}: no manoeuvre window found; judged the whole flight, take-off "
                       "included (pass --window A:B)")
        a, b = sp.window if found is None else found
        mask = np.zeros(len(t), dtype=bool)
        mask[a:b] = True
        mask &= sp.active
    elif spec == "flight":
        mask = sp.active.copy()
    else:
        try:
            lo_s, hi_s = (float(x) for x in spec.split(":"))
        except ValueError as exc:
            raise ConfigError(f"window must be manoeuvre, flight or A:B in seconds, got {spec!r}") from exc
        if not (math.isfinite(lo_s) and math.isfinite(hi_s)):  # 0:inf is no window: say flight
            raise ConfigError(f"window {spec!r}: A:B takes two finite numbers of seconds")
        if not hi_s > lo_s:
            raise ConfigError(f"window {spec!r}: the end must come after the start")
        mask = sp.active & (t >= lo_s) & (t <= hi_s)
    if mask.sum() < 2:
        raise ConfigError(f"{flight.name}: fewer than two samples with active setpoints in window {spec!r}")
    return Window(name=name, mask=mask, span_s=(float(t[mask][0]), float(t[mask][-1])), requested=spec,
                  warning=warning)
