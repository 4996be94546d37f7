"""``cfrl sim fly helix`` and ``cfrl sim step``: fast closed-loop simulation jobs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cfrl.analysis.metrics import step_response, tracking
from cfrl.control.gains import MellingerGains
from cfrl.control.trajectories import AXES, Helix, Step
from cfrl.errors import ConfigError
from cfrl.model import CF2X
from cfrl.rl.common.registry import resolve_gains
from cfrl.services.inputs import plan_helix, require_finite
from cfrl.services.outputs import check_output, write_with
from cfrl.sim.aero import AeroOptions
from cfrl.sim.closed_loop import FlightTrace, fly
from cfrl.sim.models import load_named, model_sha256


@dataclass
class SimResult:
    """What a simulated test reports; ``summary`` is the ``--json`` object."""

    summary: dict[str, Any]
    trace: FlightTrace


def _model(spec: str | CF2X) -> tuple[str, CF2X, AeroOptions]:
    """A named model (built in or calibrated under policies/models) with its aero options."""
    if isinstance(spec, CF2X):
        return spec.name, spec, AeroOptions()
    named = load_named(spec)
    return named.name, named.model, named.aero


def _gains(spec: str | MellingerGains | None) -> tuple[str, MellingerGains, str]:
    if isinstance(spec, MellingerGains):
        return "custom", spec, spec.sha256()
    return resolve_gains(spec)


def sim_helix(
    gains: str | MellingerGains | None = None,
    backend: str = "pybullet",
    height: float = 0.5,
    radius: float = 0.3,
    turns: float = 1.0,
    duration: float = 10.0,
    model: str | CF2X = "cf2x",
    plot: Path | None = None,
    ground_effect: bool = False,
    drag: bool = False,
    gui: bool = False,
    log: Path | None = None,
    overwrite: bool = False,
) -> SimResult:
    """Fly the report's helix in simulation; per-axis RMSE and max error against it.  An
    existing ``log`` is refused unless ``overwrite``."""
    # the flight's own checks (finite, the shape, at most a battery's worth and 2 m/s): a helix
    # of inf or NaN would fly a path of NaN or fail deep in the physics
    plan_helix(height=height, radius=radius, turns=turns, speed=None, duration=duration, z0=Helix.z0)
    if overwrite and log is None:
        raise ConfigError("--overwrite replaces a --log file; give --log too")
    check_output(plot, "--plot")  # before flying: a flight is not wasted on a bad path
    check_output(log, "--log", overwrite=overwrite)
    gid, g, sha = _gains(gains)
    mname, model, maero = _model(model)
    traj = Helix(radius=radius, height=height, turns=turns, duration=duration)
    aero = AeroOptions(ground_effect=ground_effect or maero.ground_effect, drag=drag or maero.drag)
    trace = fly(traj, gains=g, backend=backend, model=model, aero=aero, gui=gui)
    m = tracking(trace.pos, trace.ref)
    summary = {"command": "sim fly helix", "backend": backend, "gains": gid, "gains_sha256": sha,
               "model": mname, "model_sha256": model_sha256(model),
               "ground_effect": aero.ground_effect, "drag": aero.drag, **m.to_dict(),
               "duration_s": duration, "speed_m_s": traj.speed}
    if plot is not None:
        from cfrl.analysis.plots import plot_tracking

        write_with(Path(plot), lambda tmp: plot_tracking({gid: trace}, tmp, title=f"helix, {backend}"),
                   "--plot")
        summary["plot"] = str(plot)
    if log is not None:
        summary["log"] = str(_record(log, trace, summary, g))
    return SimResult(summary=summary, trace=trace)


def _record(log: Path, trace: FlightTrace, summary: dict[str, Any], g: MellingerGains) -> Path:
    """Write a simulated flight as a cfrl flight log, so compare-logs can set it beside real ones."""
    import json

    from cfrl.telemetry import record_trace

    meta = {"command": summary["command"], "uri": f"sim-fast://{summary['backend']}",
            "gains": summary["gains"], "gains_sha256": summary["gains_sha256"],
            "trajectory": trace.meta.get("trajectory", ""), "model": summary.get("model", "")}
    attach = {"gains.json": json.dumps(g.to_params(), indent=2).encode()}
    return write_with(Path(log), lambda tmp: record_trace(tmp, trace, meta, attach), "--log")


def sim_step(
    gains: str | MellingerGains | None = None,
    axis: str = "z",
    size: float = 0.5,
    backend: str = "pybullet",
    start: tuple[float, float, float] = (0.0, 0.0, 0.5),
    settle_s: float = 1.0,
    duration: float = 5.0,
    model: str | CF2X = "cf2x",
) -> SimResult:
    """The report's step test: step ``size`` m along ``axis``; python-control's step_info."""
    if axis not in AXES:
        raise ConfigError(f"axis must be x, y or z, got {axis!r}")
    require_finite(size=size)
    if size == 0 or abs(size) > 2.0:
        raise ConfigError("step size must be non-zero and at most 2 m")
    if axis == "z" and start[2] + size < 0.2:  # as cfrl fly step: not into the floor
        raise ConfigError(f"the step would take the drone below 0.2 m (--axis z, --size {size:g} m "
                          f"from {start[2]:g} m)")
    gid, g, sha = _gains(gains)
    mname, model, aero = _model(model)
    a = AXES[axis]
    traj = Step(start=start, axis=a, size=size, t_step=settle_s, duration=settle_s + duration)
    trace = fly(traj, gains=g, backend=backend, model=model, aero=aero)
    k = trace.t >= settle_s
    y0 = start[a]
    sm = step_response(trace.t[k] - settle_s, trace.pos[k, a], y0, y0 + size)
    summary = {"command": "sim step", "backend": backend, "gains": gid, "gains_sha256": sha,
               "model": mname, "axis": axis, "size_m": size, **sm.to_dict()}
    return SimResult(summary=summary, trace=trace)
