"""The host-side loop for low-level hover policies, through cflib at the policy's rate.

Each tick reads the 12-D state estimate (as :mod:`cfrl.flight.policy_loop` does), asks the
policy for an action and sends it:

- ``rates``: cflib's ``send_setpoint_manual(roll_rate, pitch_rate, yaw_rate, thrust %,
  rate=True)`` — generic commander type 11, which the firmware's ``manualDecoder`` turns into
  roll and pitch in rate mode, a yaw rate and a thrust; the firmware's PID attitude-rate loop
  executes it (the PID controller is selected first).  cflib negates the pitch it is given,
  so the standard-sign pitch rate goes in as it is and arrives in the legacy sign.
- ``pure-rl``: the four motor PWMs through the firmware's motor-power path
  (``motorPowerSet.enable`` = 1 and ``motorPowerSet.m1..m4``, parameter writes), with a
  position setpoint at the target streamed beside them: it feeds the commander's watchdog (no
  setpoint for 2 s stops the motors, as on link loss) and, once the override is released, the
  controller holds the target and the session lands as after any policy.  Four parameter
  writes per tick cannot be carried by the radio at 100 Hz with the latency a motor loop
  needs, so :func:`check_lowlevel_uri` refuses it on anything but ``sim://``.

The session's safety envelope applies every tick (geofence, tilt, Ctrl-C, link loss); for
pure-rl the override is released before the session responds.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field

import numpy as np

from cfrl.errors import ConfigError, FlightError
from cfrl.flight import paramio
from cfrl.flight.policy_loop import PolicyTicks, start_event
from cfrl.flight.session import FlightSession

MEASURE_HEIGHT_M = 0.3
"""Take-off height at which a policy centred on the drone's own hover command measures it, m."""


@dataclass(frozen=True)
class HoverMeasure:
    """How :func:`measure_hover_command` reads the drone's hover command at take-off.

    ``settle_s``: how long the drone holds the height before its thrust counts, s: the climb's
    end and the controller's integral still settle there.  ``window_s``: how long the thrust is
    logged then, s (100 samples a second).  ``statistic``: ``mean`` or ``median`` of the samples.
    The command swings by some ±300 counts from one quarter second to the next as the controller
    holds the height, in step with the accelerometer; over a window the drone ends at the speed
    it began with, its mean is the weight.  A low-level policy carries any offset of its centre
    into its hover (v10 on fwcal: about 4 mm of height per 10 counts);
    ``bench/hover_measure.py`` flies this recipe beside the first one (0.6 s median, no settle)."""

    settle_s: float = 1.0
    window_s: float = 3.0
    statistic: str = "mean"

    def __post_init__(self) -> None:
        if self.statistic not in ("mean", "median"):
            raise ConfigError(f"hover measurement statistic must be mean or median, got {self.statistic!r}")
        if not (math.isfinite(self.settle_s) and 0.0 <= self.settle_s <= 10.0):
            raise ConfigError(f"hover measurement settle must be 0-10 s, got {self.settle_s!r}")
        # at 100 samples a second, under 0.1 s cannot give MEASURE_MIN_SAMPLES
        if not (math.isfinite(self.window_s) and 0.1 <= self.window_s <= 30.0):
            raise ConfigError(f"hover measurement window must be 0.1-30 s, got {self.window_s!r}")


MEASURE = HoverMeasure()
"""The recipe flights use."""
MEASURE_MIN_SAMPLES = 10
MANUAL_PWM_MIN = 10001.0
MANUAL_PWM_MAX = 60000.0
"""cflib's ``send_setpoint_manual`` maps 0–100 % onto these PWM counts."""


@dataclass
class LowLevelFlight:
    """What the loop did: per tick host time s, 12-D state, command sent; actions taken."""

    t0_host: float
    t: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    """rates: thrust PWM, roll/pitch/yaw rate deg/s; pure-rl: m1..m4 PWM."""
    actions: int
    ticks: int
    late_ticks: int
    onboard_ms: np.ndarray = field(default_factory=lambda: np.empty(0))
    """Per tick, the drone's timestamp of the state it acted on, ms."""
    motor_writes_skipped: int | None = None
    """pure-rl: ticks whose motor commands were not sent, the previous tick's still in flight
    (:class:`MotorWrites`)."""
    hover_command: float | None = None
    """The hover command measured after take-off and flown about, PWM counts (None: the
    policy's own ``hover_pwm``)."""
    onboard_window_ms: tuple[int, int] | None = None
    """An onboard flight (:mod:`cfrl.flight.onboard_loop`): the drone's clock (ms) when the app
    was armed and when the watch ended, as the telemetry stamped them."""


def check_lowlevel_uri(approach: str, uri: str) -> None:
    """Refuse a motor-level policy on a link that cannot carry it (one line)."""
    if approach == "pure-rl" and not uri.startswith("sim://"):
        raise ConfigError(f"a pure-rl policy commands the motors at 100 Hz, which {uri.split(':', 1)[0]}:// "
                          "cannot carry (four parameter writes per 10 ms); it flies on sim:// only")


def thrust_percent(thrust_pwm: float) -> float:
    """The thrust percentage cflib's manual setpoint needs for ``thrust_pwm`` counts."""
    pwm = min(max(thrust_pwm, MANUAL_PWM_MIN), MANUAL_PWM_MAX)
    return 100.0 * (pwm - MANUAL_PWM_MIN) / (MANUAL_PWM_MAX - MANUAL_PWM_MIN)


def _set_param(session: FlightSession, name: str, value: int) -> None:
    """Write a parameter and wait for the firmware's echo (checked)."""
    got = paramio.write(session.drone, name, int(value))
    if int(got) != int(value):
        raise FlightError(f"{name} reads {got} after writing {value}")


def _queue_param(session: FlightSession, name: str, value: int) -> None:
    """Queue a parameter write (cflib sends them in order; no wait for the echo)."""
    session.cf.param.set_value(name, str(int(value)))


class MotorWrites:
    """The four ``motorPowerSet.m1..m4`` writes of each tick, at most one tick's in flight.

    cflib sends parameter writes one at a time, each waiting for the firmware's echo.  When
    the round trip outgrows a tick (a loaded host: measured up to 6 queued writes with three
    busy processes beside a flight), queued ticks would reach the motors later and later; so
    a tick whose predecessor's writes have not all been echoed is not queued (counted in
    ``skipped``), the motors keep the last commands, and no command is ever older than the
    one in flight.  The echo of ``m4``, written last, marks a tick's set as arrived."""

    def __init__(self, session: FlightSession) -> None:
        self.session = session
        self.queued = 0
        self.echoed = 0
        self.skipped = 0
        session.cf.param.add_update_callback(group="motorPowerSet", name="m4", cb=self._echo)

    def _echo(self, _name: str, _value: str) -> None:
        self.echoed += 1

    def offer(self, pwm: np.ndarray) -> bool:
        """Queue one tick's four commands (PWM counts) unless the last tick's are in flight;
        True if queued."""
        if self.queued > self.echoed:
            self.skipped += 1
            return False
        for k in range(4):
            _queue_param(self.session, f"motorPowerSet.m{k + 1}", int(pwm[k]))
        self.queued += 1
        return True

    def close(self) -> None:
        self.session.cf.param.remove_update_callback(group="motorPowerSet", name="m4", cb=self._echo)


def measure_hover_command(session: FlightSession, approach: str) -> float:
    """Take off to :data:`MEASURE_HEIGHT_M` with the high-level commander, let it settle and
    log what the drone commands to hold itself there (:data:`MEASURE`): the command a low-level
    policy's actions are centred on, PWM counts.  ``rates`` streams a
    collective thrust into the controller's path, so the controller's own ``stabilizer.thrust``
    (before the firmware's battery compensation); ``pure-rl`` overrides the motor ratios, so the
    mean of ``motor.m1..m4`` (after it).  At a steady hover either is the drone's own, whatever
    its mass or battery."""
    from cflib.crazyflie.log import LogConfig

    names = ["motor.m1", "motor.m2", "motor.m3", "motor.m4"] if approach == "pure-rl" \
        else ["stabilizer.thrust"]
    how = MEASURE
    session.takeoff(MEASURE_HEIGHT_M, 1.5)
    if how.settle_s > 0.0:
        session.sleep(how.settle_s)
    conf = LogConfig(name="cfrlHoverCmd", period_in_ms=10)
    for n in names:
        conf.add_variable(n, "uint16_t" if n.startswith("motor.") else "float")
    samples: list[float] = []
    conf.data_received_cb.add_callback(
        lambda _ts, data, _lc: samples.append(float(np.mean([data[n] for n in names]))))
    session.cf.log.add_config(conf)
    conf.start()
    try:
        session.sleep(how.window_s)
    finally:
        conf.stop()
        conf.delete()
    if len(samples) < MEASURE_MIN_SAMPLES:
        raise FlightError(f"measuring the hover command: {len(samples)} samples of {', '.join(names)} in "
                          f"{how.window_s:g} s (at least {MEASURE_MIN_SAMPLES} needed)")
    value = float(np.median(samples) if how.statistic == "median" else np.mean(samples))
    ceiling = MANUAL_PWM_MAX if approach == "rates" else 65535.0
    if not 0.0 < value <= ceiling:
        raise FlightError(f"the drone hovers at a command of {value:.0f}, which a {approach} policy "
                          "cannot stream")
    session.event("hover_command",
                  f"{value:.0f} PWM counts ({', '.join(names)}, {how.statistic} of {len(samples)})")
    return value


def run_lowlevel_policy(session: FlightSession, policy, target: np.ndarray, duration_s: float
                        ) -> LowLevelFlight:
    """Fly ``policy`` toward ``target`` (m) for ``duration_s`` at its control rate; a policy
    centred on the drone's own hover command (``hover_from_takeoff``) measures it first
    (:func:`measure_hover_command`) and starts from that hover."""
    measured = None
    if policy.hover_from_takeoff:
        measured = measure_hover_command(session, policy.approach)
        policy = copy.copy(policy)
        policy.hover_pwm = measured
    clock = PolicyTicks(session, policy, target, duration_s, say_every=20)
    target = clock.target
    policy.reset()
    motors = policy.approach == "pure-rl"
    cmds = []
    start_event(session, policy, target)
    writes = MotorWrites(session) if motors else None
    if not motors:
        _set_param(session, "stabilizer.controller", 1)  # the firmware's PID: its rate loop
    session.airborne = True
    try:
        for i, _, x in clock:
            a = policy.act(x, target)
            if motors:
                pwm = policy.motor_pwm(a)
                assert writes is not None
                writes.offer(pwm)
                if i == 0:
                    _set_param(session, "motorPowerSet.enable", 1)
                sent = session.send(target)
                cmd = pwm
            else:
                thrust, rates = policy.rate_command(a)
                sent = time.time()
                session.cf.commander.send_setpoint_manual(float(rates[0]), float(rates[1]),
                                                          float(rates[2]), thrust_percent(thrust), True)
                session.streaming = True
                session.record("setpoint", "manual_rate", {
                    "roll_rate": float(rates[0]), "pitch_rate": float(rates[1]),
                    "yaw_rate": float(rates[2]), "thrust": thrust}, host_t=sent)
                cmd = np.r_[thrust, rates]
            clock.sent(i, x, sent)
            cmds.append(np.asarray(cmd, dtype=float))
    finally:
        if writes is not None:
            # release the override first: whatever comes next (landing, an abort's
            # response) is flown by the controller on the streamed setpoints
            try:
                _set_param(session, "motorPowerSet.enable", 0)
            except Exception:  # noqa: BLE001 - the link may be gone; the watchdog stops the motors
                pass
            writes.close()
            if writes.skipped:
                session.event("motor_writes_skipped",
                              f"{writes.skipped} of {writes.skipped + writes.queued} ticks kept the last "
                              "motor commands (the previous tick's writes not yet echoed)")
        elif session.streaming:
            # hold the position reached while the session takes over (it lands from here)
            s = session.streams.latest()
            if s is not None and not session.drone.lost.is_set():
                try:
                    session.send(np.asarray(s.pos, dtype=float))
                except Exception:  # noqa: BLE001 - as above
                    pass
    actions = len(clock.host_t)
    session.event("trajectory_end", f"{actions} actions")
    return LowLevelFlight(t0_host=clock.t0_host, t=np.asarray(clock.host_t),
                          states=np.asarray(clock.states), commands=np.asarray(cmds), actions=actions,
                          ticks=clock.ticks, late_ticks=clock.late,
                          onboard_ms=np.asarray(clock.onboard_ms, dtype=float), hover_command=measured,
                          motor_writes_skipped=writes.skipped if writes is not None else None)
