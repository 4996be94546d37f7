"""``cfrl tune --sim`` and ``cfrl gains list/show``: the gain-tuning job and its versions.

:func:`tune_sim` trains TD3 on the circle (:mod:`cfrl.rl.tune.train`), judges the tuned, default and
random-initial sets on the report's helix and step tests with the reference physics, and
writes the next ``policies/gains/vN`` through the registry (atomically, every file hashed):

* ``gains.json`` — the tuned set, flat ``{"ctrlMel.kp_xy": …}`` (what ``--gains vN`` loads),
* ``cfclient.yaml`` — the same as a cfclient persistent-parameter file,
* ``report.json`` / ``report.md`` — helix RMSE per axis and the step-response table for the
  three sets, the gains, the learning curve, the pass/fail of "tuned no worse than default",
* ``helix.png`` / ``step.png`` — X/Y/Z against time for the three sets, and
  ``helix_error.png`` — the helix's X/Y/Z error against time (where millimetres show),
* ``actor.safetensors`` — the trained actor's weights (plain tensors), to reproduce the set,
* ``manifest.json`` — config, seed, timesteps, wall time, cfrl version, the defaults the set
  is relative to, and (added by the registry) the sha256 of every file.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.control.gains import NAMED_SETS, REPORT_GAIN_NAMES, MellingerGains
from cfrl.errors import ArtifactError, ConfigError
from cfrl.rl.common import registry
from cfrl.rl.tune.config import DEFAULT_CONFIG, TuneConfig, get_config
from cfrl.services.inputs import MAX_SEED, MAX_TIMESTEPS, require_at_most
from cfrl.services.outputs import check_folder
from cfrl.services.progress import announce_loop
from cfrl.services.tune_flights import (  # noqa: F401  (evaluate, helix_test, step_test: the job's API)
    LABELS,
    SETTLE_S,
    SetEvaluation,
    evaluate,
    helix_test,
    step_test,
)

_log = logging.getLogger(__name__)

ProgressFn = Callable[[str, int, int], None]
"""``progress(phase, done, total)``; phases ``train`` (timesteps) and ``evaluate`` (flights)."""

SETS = ("tuned", "default", "random")
"""The three gain sets every report compares, in table order."""
# The report's step-response table ("Randomly initialized vs Tuned vs Default"), for the
# side-by-side in report.md.  Its simulator and default set differ from ours (see docs/benchmarks.md).
PAPER_STEP = {
    "random": {"rise_time_s": 1.557, "settling_time_s": 2.445, "overshoot": 0.548, "peak": 1.0546},
    "tuned": {"rise_time_s": 0.649, "settling_time_s": 1.199, "overshoot": 0.0373, "peak": 1.000},
    "default": {"rise_time_s": 0.7728, "settling_time_s": 1.4028, "overshoot": 0.1901, "peak": 1.0067},
}
@dataclass
class TuneOutcome:
    """What the job did; ``summary`` is the ``--json`` object."""

    summary: dict[str, Any]
    path: Path


def _no_worse(tuned: float, default: float, tol: float = 1e-9) -> bool:
    return bool(np.isfinite(tuned) and tuned <= default + tol)


def _checks(ev: dict[str, SetEvaluation]) -> dict[str, bool]:
    """The acceptance target: tuned no worse than default on helix RMSE and step overshoot."""
    t, d = ev["tuned"], ev["default"]
    out = {f"helix_rmse_{a}": _no_worse(t.helix_rmse_m[a], d.helix_rmse_m[a]) for a in "xyz"}
    out["step_overshoot"] = _no_worse(t.step_metrics.overshoot, d.step_metrics.overshoot)
    out["all"] = all(out.values())
    return out


def _fmt(v: float, digits: int = 3) -> str:
    return "—" if not np.isfinite(v) else f"{v:.{digits}f}"


def _report_md(rep: dict[str, Any]) -> str:
    """The human-readable report."""
    lines = [f"# Gain set {rep['version']} — TD3 tuning in simulation", "",
             f"Config `{rep['config']}` ({rep['why']}), seed {rep['seed']}, "
             f"{rep['timesteps']} timesteps (flights), training {rep['train_wall_s']:.1f} s, "
             f"job {rep['wall_s']:.1f} s. Relative to `{rep['defaults']}`. "
             + (_trim_line(rep) if rep.get("feed_forward") else
                f"The helix and step tests below fly the report's CF2X on the "
                f"`{rep['eval']['backend']}` backend")
             + (f"; the set was trained on `{rep['model']}`"
                f"{' (a fresh drone around it each flight)' if rep.get('randomize') else ''}, "
                "so the population section at the end is its judgement." if rep.get("model", "cf2x") != "cf2x"
                or rep.get("randomize") else ".")
             + "", "",
             "## Helix tracking RMSE (mm)", "",
             "| set | x | y | z | 3D |", "|---|---|---|---|---|"]
    for s in SETS:
        r = rep["helix_rmse_m"][s]
        lines.append(f"| {LABELS[s]} | " + " | ".join(_fmt(1000 * r[a], 2) for a in "xyz")
                     + f" | {_fmt(1000 * rep['helix_rmse_3d_m'][s], 2)} |")
    e = rep["eval"]
    lines += ["", "![helix](helix.png)", "", "![helix error](helix_error.png)", "",
              f"## Step response ({e['step_size']:+g} m along {e['step_axis']}, python-control)", "",
              "| | " + " | ".join(LABELS[s] for s in SETS)
              + " | paper: random | paper: tuned | paper: default |",
              "|---|" + "---|" * 6]
    for key, name, scale in (("rise_time_s", "rise time (s)", 1.0),
                             ("settling_time_s", "settling time (s)", 1.0),
                             ("overshoot", "overshoot (%)", 100.0), ("peak", "peak", 1.0)):
        ours = [_fmt(scale * rep["step"][s][key]) for s in SETS]
        paper = [_fmt(scale * PAPER_STEP[s][key]) for s in ("random", "tuned", "default")]
        lines.append(f"| {name} | " + " | ".join(ours + paper) + " |")
    lines += ["", "![step](step.png)", "", "## Gains", "",
              "| gain | default | tuned | random-initial |", "|---|---|---|---|"]
    for n in REPORT_GAIN_NAMES:
        g = rep["gains"]
        lines.append(f"| ctrlMel.{n} | {g['default'][n]:.6g} | {g['tuned'][n]:.6g} | {g['random'][n]:.6g} |")
    c = rep["checks"]
    lines += ["", "## Tuned no worse than default", "",
              *(f"- {k}: {'yes' if v else 'NO'}" for k, v in c.items() if k != "all"), "",
              f"Learning curve (mean reward per batch of flights): first {rep['curve'][0]['mean']:.3f}, "
              f"last {rep['curve'][-1]['mean']:.3f}." if rep["curve"] else "", ""]
    pop = rep.get("population")
    if pop:
        lines += [f"## Across {pop['members']} drones around `{pop['model']}`", "",
                  f"The report's helix (after a {pop['test']['helix']['settle_s']:g} s hover) flown by every "
                  f"drone of the population (seed {pop['seed']}; {pop.get('redrawn', 0)} draws that could "
                  "not hover on full command drawn again) with the tuned set and the firmware defaults.", "",
                  "| set | median 3D RMSE (mm) | worst 10 % (mm) | unstable |", "|---|---|---|---|"]
        for key, name in (("set", "tuned"), ("defaults", "firmware defaults")):
            st = pop[key]
            lines.append(f"| {name} | {_fmt(1000 * st['median_rmse_3d_m'], 1)} | "
                         f"{_fmt(1000 * st['worst10_rmse_3d_m'], 1)} | "
                         f"{100 * st['unstable_fraction']:.0f} % |")
        beats = 100 * pop["beats_defaults_fraction"]
        verdict = "better" if pop["better_than_defaults"] else "not better"
        lines += ["", f"The tuned set beats the defaults on {beats:.0f} % of the drones: {verdict} "
                  "than the defaults across the population (the bar: 90 %).", ""]
    return "\n".join(lines)


def _trim_line(rep: dict[str, Any]) -> str:
    ff = rep["feed_forward"]
    return (f"Its feed-forward comes from `{ff['model']}` (`cfrl gains trim`): ctrlMel.mass "
            f"{ff['mass']:.4g} kg, massThrust {ff['mass_thrust']:.6g} (hover command "
            f"{ff['hover_command']:.0f} counts). The helix and step tests below fly `{ff['model']}` "
            f"with its effects (numpy physics on 1 ms ticks, after a {SETTLE_S:g} s hover)")


def _versions() -> dict[str, Any]:
    from cfrl.rl.common import provenance
    from cfrl.rl.tune.train import TRAIN_THREADS

    return provenance.software(torch_threads=TRAIN_THREADS)


def tune_sim(
    config: str | TuneConfig = DEFAULT_CONFIG,
    timesteps: int | None = None,
    seed: int = 0,
    progress: ProgressFn | None = None,
    root: Path | None = None,
    model: str = "cf2x",
    randomize: bool = False,
    population: int = 100,
    trim: bool | None = None,
) -> TuneOutcome:
    """Train, evaluate and write the next gains version; see the module docstring.

    ``model`` (a calibrated model) is the airframe the training flights fly, ``randomize`` a
    fresh drone of the population around it for every flight; then the tuned set and the
    firmware defaults are flown across ``population`` drones around ``model``
    (:mod:`cfrl.services.population`) and the outcome recorded in the manifest and report.
    ``trim`` (default: on for any model but cf2x) starts from the firmware defaults with the
    model's feed-forward (:mod:`cfrl.sim.trim`), keeps it, and judges the helix and step
    tests on the model itself with its effects.
    """
    import dataclasses

    from cfrl.sim.models import load_named

    if seed < 0:
        raise ConfigError("seed must be >= 0")
    require_at_most("--seed", seed, MAX_SEED, "(a 32-bit seed)")  # numpy would raise past it
    require_at_most("--timesteps", timesteps, MAX_TIMESTEPS, "timesteps")
    named = load_named(model)  # an unknown model fails before any training
    check_folder((root or registry.policies_root()) / "gains", "policies folder")  # before training
    cfg = (get_config(config) if isinstance(config, str) else config).with_timesteps(timesteps)
    if trim is None:
        trim = model != "cf2x"
    if model != cfg.env.model or randomize != cfg.env.randomize or trim != cfg.env.trim:
        cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, model=model, randomize=randomize,
                                                               trim=trim))
    from cfrl.rl.tune.env import trimmed_defaults

    base = trimmed_defaults(cfg.env)  # (a model that cannot hover fails here, before training)
    ff = None
    if trim:
        from cfrl.sim.trim import feed_forward

        ff = feed_forward(named)
    # Heavy imports (torch, SB3, matplotlib) only once the inputs are known to be good.
    from cfrl.services.tune_side import train_and_judge

    t0 = time.perf_counter()
    _log.info("tuning %s (seed %d)", cfg.name, seed)
    with tempfile.TemporaryDirectory(prefix="cfrl-tune-") as tmp:
        # the judging flights and figures run beside the learner where there is a second core
        res, ev, (helix_png, error_png, step_png) = train_and_judge(
            cfg, seed, base, named if trim else None, Path(tmp), announce_loop(
                None if progress is None else (lambda d, n: progress("train", d, n)), _log, "tuning"),
            progress)
        sets = {"tuned": res.tuned, "default": base, "random": res.random_initial}
        checks = _checks(ev)
        pop_eval = None
        if model != "cf2x" or randomize:
            from cfrl.services.population import evaluate as evaluate_population

            if progress is not None:
                progress("population", 0, 1)
            pop_eval = evaluate_population(res.tuned, "tuned", model, population, seed)
            if progress is not None:
                progress("population", 1, 1)
        version = registry.next_version("gains", root)
        wall_s = time.perf_counter() - t0
        rep: dict[str, Any] = {
            "version": version, "config": cfg.name, "why": cfg.why, "seed": seed,
            "timesteps": res.timesteps, "train_wall_s": res.wall_s, "wall_s": wall_s,
            "defaults": cfg.env.defaults, "eval": cfg.to_dict()["eval"],
            "helix_rmse_m": {k: e.helix_rmse_m for k, e in ev.items()},
            "helix_rmse_3d_m": {k: e.helix_rmse_3d_m for k, e in ev.items()},
            "step": {k: e.step_metrics.to_dict() for k, e in ev.items()},
            "paper_step": PAPER_STEP,
            "gains": {k: {n: getattr(g, n) for n in REPORT_GAIN_NAMES} for k, g in sets.items()},
            "actions": {"tuned": res.tuned_action.tolist(), "random": res.random_action.tolist()},
            "checks": checks, "curve": res.curve, "model": model, "randomize": randomize,
            "population": pop_eval,
        }
        if ff is not None:
            rep["feed_forward"] = ff.to_dict()
        rep_json = _clean(rep)
        files: dict[str, bytes | Path] = {
            registry.GAINS_FILE: (json.dumps(res.tuned.to_params(), indent=2) + "\n").encode(),
            "cfclient.yaml": _cfclient_file(res.tuned, Path(tmp) / "cfclient.yaml"),
            "report.json": (json.dumps(rep_json, indent=2) + "\n").encode(),
            "report.md": _report_md(rep).encode(),
            "helix.png": helix_png,
            "helix_error.png": error_png,
            "step.png": step_png,
            "actor.safetensors": res.actor_safetensors(),
        }
        manifest = {
            "config_name": cfg.name, "config": cfg.to_dict(), "seed": seed,
            "timesteps": res.timesteps, "wall_s": wall_s, "train_wall_s": res.wall_s,
            "defaults": cfg.env.defaults, "defaults_params": base.to_params(),
            "gains_sha256": res.tuned.sha256(),
            "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "software": _versions(), "checks": checks,
            "model": model, "randomize": randomize, "population": pop_eval,
        }
        if ff is not None:
            manifest["feed_forward"] = ff.to_dict()
        written = registry.write_version("gains", files, _clean(manifest), root=root, name=version)
    summary = {
        "command": "tune --sim", "version": written.name, "id": written.id, "path": str(written.path),
        "config": cfg.name, "seed": seed, "timesteps": res.timesteps, "wall_s": wall_s,
        "train_wall_s": res.wall_s, "defaults": cfg.env.defaults,
        "helix_rmse_m": rep_json["helix_rmse_m"], "step": rep_json["step"], "checks": checks,
        "gains": rep_json["gains"]["tuned"], "gains_sha256": res.tuned.sha256(),
        "model": model, "randomize": randomize, "population": rep_json["population"],
        "trim": trim, "feed_forward": None if ff is None else ff.to_dict(),
    }
    return TuneOutcome(summary=summary, path=written.path)


def _cfclient_file(gains: MellingerGains, path: Path) -> Path:
    """``gains`` as a cfclient parameter file (every gain a stored entry over the firmware
    default), written by cflib's ParamFileManager."""
    from cfrl.flight.cfclient_file import state, write_param_file

    base = NAMED_SETS["firmware"].to_params()
    write_param_file(path, {n: state(True, base[n], v) for n, v in gains.to_params().items()})
    return path


def _clean(obj: Any) -> Any:
    """JSON-ready: numpy scalars to Python, NaN/inf to None (JSON has neither)."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def list_gain_versions(root: Path | None = None) -> list[dict[str, Any]]:
    """Every ``policies/gains/vN``: its manifest's headline, or why it cannot be used."""
    rows = []
    for name in registry.list_versions("gains", root):
        try:
            v = registry.resolve("gains", name, root)
        except ArtifactError as exc:
            rows.append({"version": name, "valid": False, "error": str(exc)})
            continue
        m = v.manifest
        rows.append({"version": name, "id": v.id, "path": str(v.path), "valid": True,
                     "config": m.get("config_name"), "seed": m.get("seed"),
                     "timesteps": m.get("timesteps"), "defaults": m.get("defaults"),
                     "created_utc": m.get("created_utc"), "wall_s": m.get("wall_s"),
                     "gains_sha256": m.get("gains_sha256"),
                     "checks_passed": (m.get("checks") or {}).get("all")})
    return rows


def show_gain_version(spec: str, root: Path | None = None) -> dict[str, Any]:
    """One verified version: its gains beside their defaults, and its evaluation."""
    v = registry.resolve("gains", spec, root)
    gains = registry.load_version_gains(v)
    sha = gains.sha256()
    m = v.manifest
    base = NAMED_SETS.get(str(m.get("defaults")), NAMED_SETS["firmware"])
    out: dict[str, Any] = {
        "version": v.name, "id": v.id, "path": str(v.path), "gains_sha256": sha,
        "config": m.get("config_name"), "seed": m.get("seed"), "timesteps": m.get("timesteps"),
        "wall_s": m.get("wall_s"), "defaults": m.get("defaults"), "created_utc": m.get("created_utc"),
        "cfrl_version": (m.get("software") or {}).get("cfrl"),
        "gains": {n: {"value": getattr(gains, n), "default": getattr(base, n)} for n in REPORT_GAIN_NAMES},
        "files": sorted(m.get("files", {})),
    }
    report = v.path / "report.json"
    if report.is_file() and "report.json" in m.get("files", {}):
        rep = json.loads(report.read_text())
        out["helix_rmse_m"] = rep.get("helix_rmse_m")
        out["step"] = rep.get("step")
        out["checks"] = rep.get("checks")
    return out
