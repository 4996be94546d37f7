"""Fit a few model constants to real flights by flying their setpoints in simulation.

Each candidate model flies every fitted flight's recorded setpoint stream with the same
firmware controller (:func:`cfrl.sim.replay.replay_setpoints`, fast numpy path); the objective
is the mean, over the flights, of the 3D RMS difference between the simulated and the real
path over each flight's active window.  The search is a coordinate-wise grid refinement: each
round evaluates a grid of values of one parameter (a batch of models flown side by side), keeps
the best, and narrows the grid around it.  It needs no gradients, is deterministic, and shows
how flat the objective is.

Parameters that the shared flights support (see :data:`PARAMS`): the thrust map (rotor speed
per PWM count: a sagging battery and worn motors make a real drone need far more PWM to hover
than the model) and rotor drag.  Motor lag is offered but is not identifiable from positions
at these speeds.  Mass is not offered: for the position dynamics it trades one for one with
the thrust map.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cfrl.control.gains import FIRMWARE_DEFAULTS, MellingerGains
from cfrl.errors import ConfigError
from cfrl.model import CF2X, DEFAULT_MODEL
from cfrl.realdata.estimate_error import LoggedError, logged_estimate_error
from cfrl.realdata.flight import RealFlight
from cfrl.sim.aero import AeroOptions
from cfrl.sim.effects import NONE, Effects
from cfrl.sim.replay import ReplayTrace, replay_setpoints, sim_origin


@dataclass(frozen=True)
class Param:
    """One fitted quantity: its range, its value in the base model, and how it sets a model."""

    name: str
    lo: float
    hi: float
    base: float
    doc: str
    apply: Callable[[CF2X, CF2X, float], CF2X]
    """(model, base model, value) -> model with the value set."""


def path_rms_3d(real_pos: np.ndarray, sim_pos: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """3D path RMS difference (m) of each of N simulated paths ``sim_pos`` (T, N, 3) from
    ``real_pos`` (T, 3), over ``mask`` (T,): the objective, shape (N,)."""
    real_pos = np.asarray(real_pos, dtype=float)
    sim_pos = np.asarray(sim_pos, dtype=float)
    mask = np.asarray(mask, dtype=bool)
    if sim_pos.ndim != 3 or sim_pos.shape[0] != len(real_pos) or mask.sum() < 2:
        raise ConfigError("path_rms_3d needs (T, N, 3) paths and at least two judged samples")
    d = sim_pos[mask] - real_pos[mask][:, None, :]
    return np.sqrt(np.mean(np.sum(d**2, axis=2), axis=0))


def _thrust_map(m: CF2X, base: CF2X, s: float) -> CF2X:
    # full PWM now turns the rotors s times as fast: the thrust-to-weight ratio goes with s²
    return m.replace(pwm2rpm_scale=base.pwm2rpm_scale * s, pwm2rpm_const=base.pwm2rpm_const * s,
                     thrust2weight=base.thrust2weight * s * s)


def _drag(m: CF2X, base: CF2X, k: float) -> CF2X:
    return m.replace(drag_xy=base.drag_xy * k, drag_z=base.drag_z * k)


def _tau(m: CF2X, base: CF2X, tau: float) -> CF2X:
    return m.replace(motor_tau=tau)


PARAMS: dict[str, Param] = {p.name: p for p in (
    Param("thrust_map_scale", 0.5, 1.3, 1.0,
          "rotor speed per PWM count relative to the base model (slope and offset of the map "
          "together; thrust goes with its square)", _thrust_map),
    Param("drag_scale", 0.0, 3.0, 0.0,
          "rotor drag coefficients relative to the base model's, flown with drag on "
          "(0: no drag, as the default simulation)", _drag),
    Param("motor_tau", 0.0, 0.08, 0.0, "first-order motor time constant, s", _tau),
    Param("drag_k", 0.0, 1.5, 0.0, "linear drag −k·v of the effects (cfrl.sim.effects), s⁻¹",
          lambda m, base, v: m),
    Param("thrust_curve_k", 0.3, 1.0, 0.6,
          "rotor thrust as a multiple of the firmware's thrust-stand curve (cfrl.sim.effects; "
          "with the thrust_curve effect)", lambda m, base, v: m),
)}
EFFECT_PARAMS: dict[str, Callable[[Effects, float], Effects]] = {
    "drag_k": lambda e, v: dataclasses.replace(e, drag_k=v),
    "thrust_curve_k": lambda e, v: dataclasses.replace(e, thrust_curve_k=v),
}
"""Parameters that set the effects between controller and rotors rather than the airframe."""
NEAR_BEST = 1.05
"""The fitted uncertainty: the values whose objective is within 5 % of the best (the others at
their best), a profile of how flat the objective is."""
DEFAULT_FIT = ("thrust_map_scale", "drag_scale")
MIN_POINTS = 4
"""Fewest grid points per parameter and round: with 3, a refined grid (±one step around the
best) would be no finer than the one before."""
MAX_POINTS = 64
"""Most grid points per parameter and round.  Each round flies a batch of up to points + 1
candidate models side by side through every flight, recording 17 doubles per model per 1 ms
physics step (136 kB per model per second of flight: 5.8 MB for a 42 s flight), and keeps
every candidate's trace at the flight's own samples (112 B each: 0.47 MB per candidate for
a 42 s NanoBench flight).  At 64 a batch on a 42 s flight holds about 0.4 GB, and the default
4 rounds of 2 parameters on the five shared flights keep about 1.2 GB of traces; the wall time
hardly grows with the points (the batch is vectorised)."""
RANGE_TOUCH = 1e-9
"""A value or interval end within this fraction of its range from a bound reaches it."""
FITTED_AERO = AeroOptions(drag=True)
"""Effects simulated while fitting: rotor drag on (its coefficient is fitted, 0 allowed)."""


@dataclass
class Target:
    """A flight prepared for replay: its frame origin and judged window."""

    flight: RealFlight
    origin: np.ndarray
    mask: np.ndarray
    estimate_error: LoggedError | None = None
    """The flight's own estimate error its replays' controllers see, or None
    (:func:`cfrl.realdata.estimate_error.logged_estimate_error`)."""


def target(flight: RealFlight, model: CF2X = DEFAULT_MODEL, mask: np.ndarray | None = None,
           estimate_error: bool = False) -> Target:
    """``flight`` ready to be replayed and judged over ``mask`` (default: its active setpoints);
    with ``estimate_error`` its replays fly its own logged estimate error."""
    m = flight.setpoint.active.copy() if mask is None else np.asarray(mask, dtype=bool)
    err = logged_estimate_error(flight) if estimate_error else None
    return Target(flight=flight, origin=sim_origin(flight, model), mask=m, estimate_error=err)


def fly_models(tg: Target, models: Sequence[CF2X], controller: str = "pid",
               gains: MellingerGains = FIRMWARE_DEFAULTS, aero: AeroOptions | None = None,
               progress: Callable[[int, int], None] | None = None,
               effects: Sequence[Effects] | None = None) -> ReplayTrace:
    """Replay a target's setpoints with each of ``models`` (and its ``effects``) side by side."""
    f = tg.flight
    e = tg.estimate_error
    return replay_setpoints(f.setpoint, models, tg.origin, f.initial_yaw(), controller, gains, aero,
                            progress, effects=effects, vbat=f.vbat,
                            pos_error=None if e is None else e.pos,
                            vel_error=None if e is None else e.vel,
                            att_error=None if e is None else e.att)


def effects_for(values: dict[str, float], base: Effects = NONE) -> Effects:
    """``base`` with each effect parameter in ``values`` set."""
    e = base
    for name, v in values.items():
        if name in EFFECT_PARAMS:
            e = EFFECT_PARAMS[name](e, float(v))
    return e


def model_for(values: dict[str, float], base: CF2X = DEFAULT_MODEL) -> CF2X:
    """``base`` with each fitted parameter in ``values`` set."""
    m = base
    for name, v in values.items():
        m = PARAMS[name].apply(m, base, float(v))
    return m


@dataclass
class Evaluation:
    """One candidate: its parameter values, objective (m) and per-flight path RMS (m)."""

    values: dict[str, float]
    objective_m: float
    per_flight_m: list[float]


@dataclass
class Fit:
    """The outcome of :func:`fit`: the best ``values`` and ``model``, the ``before`` and
    ``best`` evaluations, every evaluation in order, and the best traces per flight."""

    params: tuple[str, ...]
    values: dict[str, float]
    model: CF2X
    aero: AeroOptions
    before: Evaluation
    best: Evaluation
    history: list[Evaluation]
    best_traces: list[ReplayTrace] = field(default_factory=list)
    before_traces: list[ReplayTrace] = field(default_factory=list)

    def interval(self, name: str) -> tuple[float, float]:
        """The range of ``name`` over the evaluations with the other parameters at their best
        whose objective is within :data:`NEAR_BEST` of the best (see there)."""
        near = [e.values[name] for e in self.history
                if all(abs(e.values[k] - self.values[k]) < 1e-9 for k in self.params if k != name)
                and e.objective_m <= NEAR_BEST * self.best.objective_m]
        return (min(near), max(near)) if near else (self.values[name], self.values[name])

    def summary(self) -> dict[str, Any]:
        return {"params": list(self.params), "values": self.values,
                "objective_before_m": self.before.objective_m, "objective_after_m": self.best.objective_m,
                "evaluations": len(self.history)}


def check_grid(rounds: int, points: int) -> None:
    """A ConfigError unless ``rounds`` >= 1 and :data:`MIN_POINTS` <= ``points`` <=
    :data:`MAX_POINTS` (see there)."""
    if rounds < 1:
        raise ConfigError(f"calibration needs --rounds >= 1, got {rounds}")
    if not MIN_POINTS <= points <= MAX_POINTS:
        raise ConfigError(f"calibration needs --points >= {MIN_POINTS} and <= {MAX_POINTS} (grid points per "
                          f"parameter and round, each a model flown through every flight), got {points}")


def range_warnings(values: dict[str, float], intervals: dict[str, tuple[float, float]],
                   spans: dict[str, tuple[float, float]]) -> list[str]:
    """Warnings for the fitted ``values`` whose allowed range (``spans``, lo, hi) may have cut
    the fit short: a value at an end of its range, or, short of that, its uncertainty interval
    (``intervals``, :meth:`Fit.interval`) reaching (touching or crossing) a bound.  One per
    parameter and bound, naming the parameter, its value, interval and the bound."""
    out: list[str] = []
    for p, v in values.items():
        lo, hi = spans[p]
        ilo, ihi = intervals[p]
        tol = RANGE_TOUCH * (hi - lo)
        for side, bound, at, reach in (("lower", lo, v <= lo + tol, ilo <= lo + tol),
                                       ("upper", hi, v >= hi - tol, ihi >= hi - tol)):
            if at:
                out.append(f"{p} = {v:g} is at the {side} end of its range [{lo:g}, {hi:g}]: the best "
                           "fit may lie beyond it")
            elif reach:
                out.append(f"{p} = {v:g}: its uncertainty interval [{ilo:g}, {ihi:g}] reaches the {side} "
                           f"bound {bound:g} of its range [{lo:g}, {hi:g}]: the best fit may lie beyond it")
    return out


def _grid(p: Param, centre: float, step: float, points: int, first: bool) -> np.ndarray:
    if first:
        g = np.linspace(p.lo, p.hi, points)
    else:
        # the centre (the best so far) is always a candidate, so a round never loses ground
        g = np.append(centre + step * np.linspace(-1.0, 1.0, points), centre)
    # rounded so that reports read 0.75, not 0.7499999999999999
    return np.unique(np.round(np.clip(g, p.lo, p.hi), 10))


def fit(
    flights: Sequence[RealFlight],
    params: Sequence[str] = DEFAULT_FIT,
    base: CF2X = DEFAULT_MODEL,
    controller: str | Sequence[str] = "pid",
    gains: MellingerGains = FIRMWARE_DEFAULTS,
    rounds: int = 3,
    points: int = 5,
    progress: Callable[[int, int], None] | None = None,
    masks: Sequence[np.ndarray] | None = None,
    effects: Effects | Sequence[Effects] = NONE,
    ranges: dict[str, tuple[float, float]] | None = None,
    estimate_error: bool = False,
) -> Fit:
    """Fit ``params`` of ``base`` to ``flights`` (see the module notes).

    ``rounds`` passes over the parameters, each a grid of ``points`` values: the first spans
    the parameter's whole range, each later one ±one previous grid step around the best.
    The ``before`` evaluation is ``base`` as the default simulation flies it (no drag).
    ``controller`` is one for all flights or one per flight; ``masks`` the judged samples of
    each flight (default: its active setpoints); ``effects`` the effects each candidate flies
    with (one for all flights or one per flight: a flight's own trim), their fitted parameters
    (:data:`EFFECT_PARAMS`) set per candidate; ``ranges`` narrows a parameter's search range
    (within its own); ``estimate_error`` has every replay fly its flight's own logged estimate
    error.  ``progress(done, total)`` counts candidate flights.
    """
    unknown = [p for p in params if p not in PARAMS]
    if unknown or not params:
        raise ConfigError(f"unknown calibration parameter(s) {', '.join(unknown) or '(none)'}; "
                          f"choose from {', '.join(PARAMS)}")
    if len(set(params)) != len(params):
        raise ConfigError("each calibration parameter may be named once")
    check_grid(rounds, points)
    if not flights:
        raise ConfigError("calibration needs at least one real flight")
    ctrls = [controller] * len(flights) if isinstance(controller, str) else list(controller)
    if len(ctrls) != len(flights) or (masks is not None and len(masks) != len(flights)):
        raise ConfigError("calibration needs one controller (or one per flight) and one mask per flight")
    targets = [target(f, base, None if masks is None else masks[i], estimate_error)
               for i, f in enumerate(flights)]
    effs = [effects] * len(flights) if isinstance(effects, Effects) else list(effects)
    if len(effs) != len(flights):
        raise ConfigError("calibration needs one set of effects, or one per flight")
    fitted_aero = FITTED_AERO if "drag_scale" in params else AeroOptions()
    per_round = points + (len(params) - 1) * points + (rounds - 1) * len(params) * (points - 1)
    total = (per_round + 1) * len(targets)
    done = [0]

    def tick(n: int) -> None:
        done[0] += n
        if progress is not None:
            progress(done[0], total)

    def run(models: list[CF2X], aero: AeroOptions,
            values: list[dict[str, float]] | None) -> tuple[np.ndarray, list[list[ReplayTrace]]]:
        scores = np.zeros((len(targets), len(models)))
        traces: list[list[ReplayTrace]] = []
        for i, tg in enumerate(targets):
            e = None if values is None else [effects_for(v, effs[i]) for v in values]
            tr = fly_models(tg, models, ctrls[i], gains, aero, effects=e)
            scores[i] = path_rms_3d(tg.flight.truth.pos, tr.pos, tg.mask)
            traces.append([tr.single(j) for j in range(len(models))])
            tick(len(models))
        return scores, traces

    s0, tr0 = run([base], AeroOptions(), None)
    before = Evaluation({p: PARAMS[p].base for p in params}, float(s0[:, 0].mean()), s0[:, 0].tolist())
    values = {p: PARAMS[p].base for p in params}
    cache: dict[tuple[float, ...], tuple[Evaluation, list[ReplayTrace]]] = {}
    history: list[Evaluation] = []
    spans = {p: PARAMS[p] for p in params}
    for name, (lo, hi) in (ranges or {}).items():
        if name not in spans or not PARAMS[name].lo <= lo < hi <= PARAMS[name].hi:
            raise ConfigError(f"range {name} = [{lo:g}, {hi:g}] is not a fitted parameter's sub-range")
        spans[name] = dataclasses.replace(PARAMS[name], lo=lo, hi=hi)
    steps = {p: (spans[p].hi - spans[p].lo) / (points - 1) for p in params}
    for r in range(rounds):
        for name in params:
            p = spans[name]
            grid = _grid(p, values[name], steps[name], points, r == 0)
            cands = [{**values, name: float(g)} for g in grid]
            keys = [tuple(round(c[k], 9) for k in params) for c in cands]
            todo = [i for i, k in enumerate(keys) if k not in cache]
            if todo:
                scores, traces = run([model_for(cands[i], base) for i in todo], fitted_aero,
                                     [cands[i] for i in todo])
                for col, i in enumerate(todo):
                    ev = Evaluation(cands[i], float(scores[:, col].mean()), scores[:, col].tolist())
                    cache[keys[i]] = (ev, [traces[f][col] for f in range(len(targets))])
                    history.append(ev)
            best_i = min(range(len(cands)), key=lambda i: cache[keys[i]][0].objective_m)
            values = dict(cands[best_i])
            if r > 0:
                steps[name] = steps[name] * 2.0 / (points - 1)
    key = tuple(round(values[k], 9) for k in params)
    best, best_traces = cache[key]
    if progress is not None:
        progress(total, total)
    return Fit(params=tuple(params), values=values, model=model_for(values, base), aero=fitted_aero,
               before=before, best=best, history=history, best_traces=best_traces,
               before_traces=[t[0] for t in tr0])
