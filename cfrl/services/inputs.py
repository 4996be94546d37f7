"""Checks of numeric command options, made before anything connects or flies."""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable
from typing import TYPE_CHECKING

from cfrl.errors import ConfigError

if TYPE_CHECKING:
    from cfrl.config import FlightLimits
    from cfrl.control.trajectories import Helix

MAX_FLIGHT_S = 600.0
"""The longest flight an option may ask for, s: a battery's worth (a Crazyflie 2.x flies about
seven minutes on a charge)."""
MAX_SPEED_M_S = 2.0
"""The fastest helix, m/s: the top of ``cfrl fly helix --speed``'s range."""
MAX_WAIT_S = threading.TIMEOUT_MAX
"""The longest span of time an option may give, s: what this system can wait for
(``threading.TIMEOUT_MAX``: about 292 years on Linux, 49 days on Windows).  A longer one is not
a time but a typo; leaving the option out is how to say "no limit"."""


MAX_SEED = 2**32 - 1
"""The largest seed: numpy's and SB3's seeding take 32 bits (as ``gains check`` and ``sim://``)."""
MAX_TIMESTEPS = 10**9
"""The largest training budget, timesteps: weeks of training on a workstation, far past every
preset (tens of thousands to a few million)."""
MAX_EPISODES = 1000
"""The most episodes per start or per point of an evaluation (the defaults: 1 and 3)."""
MAX_STEPS = 100_000
"""The most actions per episode: 1000 s at 100 Hz (the presets' episodes are 100 to 1500)."""
MAX_MEMBERS = 10_000
"""The largest population of an evaluation (the defaults: 20 and 100 drones)."""


def require_at_most(option: str, value: int | None, hi: int, what: str) -> None:
    """ConfigError naming ``option`` when the integer ``value`` is above ``hi`` (``what``: the
    unit and why, for the line); None is "not given".  A value of thousands of digits is shown
    by its length, so the line stays one short line."""
    if value is None or value <= hi:
        return
    text = str(value)
    shown = text if len(text) <= 20 else f"{text[:6]}… ({len(text)} digits)"
    raise ConfigError(f"{option} {shown}: at most {hi:,} {what}")


def require_finite(**options: float | Iterable[float] | None) -> None:
    """ConfigError naming the first option (``radius=…`` as ``--radius``) that is not a
    finite number (or holds one that is not); None is "not given"."""
    for name, value in options.items():
        if value is None:
            continue
        values = list(value) if isinstance(value, Iterable) else [value]
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                flag = "--" + name.replace("_", "-")
                raise ConfigError(f"{flag} must be a finite number, got {v!r}")


def require_in(option: str, value: float | None, lo: float, hi: float, unit: str, *,
               lo_open: bool = False) -> None:
    """ConfigError naming ``option`` (``--duration``) unless ``value`` is a finite number in
    [``lo``, ``hi``] (``(lo, hi]`` with ``lo_open``), in ``unit``; None is "not given"."""
    if value is None:
        return
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if number and math.isfinite(value) and (lo < value if lo_open else lo <= value) and value <= hi:
        return
    shown = f"{value:g}" if isinstance(value, float) else repr(value)[:40]  # not 5000 digits
    raise ConfigError(f"{option} must be a finite number in {'(' if lo_open else '['}{lo:g}, {hi:g}] "
                      f"{unit}, got {shown}")


def plan_helix(*, height: float, radius: float, turns: float, speed: float | None,
               duration: float | None, z0: float, limits: FlightLimits | None = None) -> Helix:
    """The helix ``cfrl fly helix`` (``fleet fly helix``, ``sim fly helix``) flies, centred on the
    origin, its options checked one by one (ConfigError naming the option): ``speed`` m/s sets
    the duration from the path length, else ``duration`` s (default 10).  Either way the helix
    takes at most :data:`MAX_FLIGHT_S` and flies at most :data:`MAX_SPEED_M_S`, so a huge
    radius, rise or number of turns is refused here rather than as a path of inf or NaN.  With
    ``limits`` a helix that fits in the geofence box nowhere (wider, or its altitudes outside
    it) is refused first, as a geofence error; where it flies is the caller's to check."""
    from cfrl.control.trajectories import Helix

    require_finite(height=height, radius=radius, turns=turns, speed=speed, duration=duration, z0=z0)
    for flag, value, ok, need in (("--radius", radius, radius >= 0, "radius >= 0 m"),
                                  ("--turns", turns, turns > 0, "turns > 0"),
                                  ("--height", height, height >= 0, "height >= 0 m"),
                                  ("--z0", z0, z0 > 0.1, "a start above 0.1 m")):
        if not ok:
            raise ConfigError(f"{flag} {value:g}: the helix needs {need}")
    if speed is not None and duration is not None:
        raise ConfigError("give --speed or --duration, not both")
    if limits is not None:
        lo, hi = limits.geofence_min, limits.geofence_max
        if 2 * radius > min(hi[0] - lo[0], hi[1] - lo[1]) or z0 < lo[2] or z0 + height > hi[2]:
            box = " .. ".join("(" + ", ".join(f"{v:g}" for v in c) + ")" for c in (lo, hi))
            raise ConfigError(f"the helix (--radius {radius:g} m, --height {height:g} m, --z0 {z0:g} m) "
                              f"fits nowhere in the geofence box {box} m")
    shape = f"--radius {radius:g} m, --height {height:g} m, --turns {turns:g}"
    if speed is not None:
        if not 0.01 <= speed <= MAX_SPEED_M_S:
            raise ConfigError(f"speed must be in [0.01, {MAX_SPEED_M_S:g}] m/s, got {speed:g}")
        helix = Helix.at_speed(speed, radius=radius, height=height, turns=turns, z0=z0)
        if helix.duration > MAX_FLIGHT_S:
            raise ConfigError(f"the helix ({shape}) takes {helix.duration:.3g} s at --speed {speed:g} m/s; "
                              f"at most {MAX_FLIGHT_S:g} s (a battery's worth)")
        return helix
    d = 10.0 if duration is None else duration
    if not 0 < d <= MAX_FLIGHT_S:
        raise ConfigError(f"--duration {d:g}: the helix needs duration > 0 s, at most {MAX_FLIGHT_S:g} s "
                          "(a battery's worth)")
    helix = Helix(radius=radius, height=height, turns=turns, duration=d, z0=z0)
    if helix.speed > MAX_SPEED_M_S:
        raise ConfigError(f"the helix ({shape}) in --duration {d:g} s flies {helix.speed:.3g} m/s; "
                          f"at most {MAX_SPEED_M_S:g} m/s")
    return helix
