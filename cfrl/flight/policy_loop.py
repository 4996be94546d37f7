"""The host-side policy loop: a learned hover policy flying a drone through cflib at 50 Hz.

Each tick reads the 12-D state from the drone's telemetry (``stateEstimate`` position and
velocity, attitude converted from degrees and the legacy pitch, ``gyro`` converted to rad/s:
:meth:`cfrl.flight.streams.StateSample.state12`), asks the policy for an action and streams a
position setpoint, as the policy was trained (:class:`cfrl.rl.common.policy.HoverPolicy`):

- ``closed-loop`` and ``discrete``: a new setpoint pos + Δ, held (re-sent every tick, which
  also feeds the firmware's watchdog) until the drone is within ``reach_tol_m`` of it or
  ``step_timeout_s`` has passed;
- ``open-loop``: a new setpoint pos + Δ every tick.

``pure-rl`` commands the motors directly, which no CRTP setpoint does; it is refused.  The
flight starts from wherever the drone is (on the floor, as in training) and the session
lands it at the end.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from cfrl.errors import ConfigError, FlightError
from cfrl.flight.session import FlightSession
from cfrl.flight.units import ONBOARD_CLOCK_WRAP_MS

FLYABLE_APPROACHES = ("closed-loop", "discrete", "open-loop")


@dataclass
class PolicyFlight:
    """What the loop did: per tick host time s, 12-D state, setpoint m; actions taken;
    ``onboard_ms``: per tick, the drone's timestamp of the state it acted on."""

    t0_host: float
    t: np.ndarray
    states: np.ndarray
    setpoints: np.ndarray
    actions: int
    ticks: int
    late_ticks: int
    onboard_ms: np.ndarray = field(default_factory=lambda: np.empty(0))


def check_flyable(approach: str) -> None:
    """Refuse approaches a drone cannot be flown with over CRTP."""
    if approach not in FLYABLE_APPROACHES:
        raise ConfigError(f"a {approach} policy commands the motors directly, which no CRTP setpoint "
                          f"can carry; cfrl flies {', '.join(FLYABLE_APPROACHES)} policies")


class PolicyTicks:
    """The clock every policy flight runs on: ``ticks`` ticks at the policy's control rate.

    Iterating waits for each tick's due time (a tick more than a period late is counted in
    ``late``), applies the session's safety rules, and yields ``(tick, t, state12)`` with ``t``
    the tick's time since the first one, s, and the drone's latest 12-D state (FlightError
    when there is none).  Ticks are due on the host's clock and on the drone's: a drone whose
    own clock fell behind the host's (a simulated one starved of CPU: its telemetry's onboard
    stamps lag) is waited for, so tick ``i`` acts on the drone's state of its ``i``-th period
    and the flight lasts ``duration_s`` of the drone's time, not only of the host's.  After
    sending, the loop calls :meth:`sent`, which records the reference (the target, still) and
    the state, and says how far the drone is from the target every ``say_every`` ticks.  The
    clock starts at the first tick.
    """

    def __init__(self, session: FlightSession, policy, target: np.ndarray, duration_s: float,
                 say_every: int) -> None:
        self.session, self.policy, self.duration_s, self.say_every = session, policy, duration_s, say_every
        self.target = np.asarray(target, dtype=float)
        self.period = 1.0 / float(policy.control_hz)
        self.ticks = int(math.floor(duration_s * float(policy.control_hz) + 1e-9))
        self.late = 0
        self.t0_host = time.time()
        self.host_t: list[float] = []
        self.states: list[np.ndarray] = []
        self.onboard_ms: list[int] = []
        self._tick_ms = 0

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
        start = time.monotonic()
        self.t0_host = time.time()
        first_ms: int | None = None
        # the latest sample is up to one telemetry period old, plus the link's delay: only a
        # drone further behind than that (and two ticks) counts as behind
        slack_ms = self.session.streams.period_ms + 2000.0 * self.period
        for i in range(self.ticks):
            delay = start + i * self.period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -self.period:
                self.late += 1
            self.session.check(True)
            s = self.session.streams.latest()
            if s is None:
                raise FlightError("no state from the drone for the policy")
            if first_ms is None:
                first_ms = s.onboard_ms
            while (s.onboard_ms - first_ms) % ONBOARD_CLOCK_WRAP_MS < 1000.0 * i * self.period - slack_ms:
                time.sleep(min(self.period, 0.005))  # the link-age rule ends a wait for a dead link
                self.session.check(True)
                s = self.session.streams.latest() or s
            self._tick_ms = s.onboard_ms
            yield i, i * self.period, s.state12()

    def sent(self, i: int, x: np.ndarray, host_t: float) -> None:
        """Tick ``i`` (state ``x``) was sent at host time ``host_t`` s."""
        tt = i * self.period
        self.session.record("reference", tt, self.target, np.zeros(3), host_t=host_t)
        self.host_t.append(host_t)
        self.states.append(x)
        self.onboard_ms.append(self._tick_ms)
        if i % self.say_every == 0:
            d = float(np.linalg.norm(x[:3] - self.target))
            self.session.say(f"policy {self.policy.name}: {d:.3f} m from the target", tt / self.duration_s)


def start_event(session: FlightSession, policy, target: np.ndarray) -> None:
    """The ``trajectory_start`` event of a policy flight."""
    goal = ", ".join(f"{v:+.2f}" for v in np.asarray(target, dtype=float))
    session.event("trajectory_start", f"policy {policy.name} ({policy.approach}) to ({goal}) m")


def run_policy(session: FlightSession, policy, target: np.ndarray, duration_s: float) -> PolicyFlight:
    """Fly ``policy`` toward ``target`` (m) for ``duration_s`` at the policy's control rate."""
    check_flyable(policy.approach)
    clock = PolicyTicks(session, policy, target, duration_s, say_every=10)
    target = clock.target
    sp: np.ndarray | None = None
    step_started = 0.0
    actions = 0
    sps = []
    start_event(session, policy, target)
    session.airborne = True  # streamed setpoints lift it: every rule applies from here on
    for i, tt, x in clock:
        reached = sp is not None and float(np.linalg.norm(x[:3] - sp)) < policy.reach_tol_m
        timed_out = sp is not None and tt - step_started >= policy.step_timeout_s
        if sp is None or policy.approach == "open-loop" or reached or timed_out:
            sp = np.asarray(policy.setpoint(x, target), dtype=float)
            step_started = tt
            actions += 1
        clock.sent(i, x, session.send(sp))
        sps.append(sp.copy())
    session.event("trajectory_end", f"{actions} actions")
    return PolicyFlight(t0_host=clock.t0_host, t=np.asarray(clock.host_t), states=np.asarray(clock.states),
                        setpoints=np.asarray(sps), actions=actions, ticks=clock.ticks,
                        late_ticks=clock.late, onboard_ms=np.asarray(clock.onboard_ms, dtype=float))
