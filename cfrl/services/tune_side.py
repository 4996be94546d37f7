"""The tune job's judging flights and plots, on the host's second core while TD3 learns.

:func:`train_and_judge` is :func:`cfrl.services.tune.tune_sim`'s middle: TD3 trains in this
process while a :class:`~cfrl.rl.common.side.Side` worker imports the flights' and plots'
libraries (pybullet, python-control, matplotlib), flies the firmware defaults' helix and step
tests, then the random-initial set's as soon as the first warm-up flights name it.  Once the
tuned set is known its helix flies here and its step test there, and the worker draws the
three figures.  Every flight and figure is the one the job made in turn before (each is a
fresh simulation and a fresh figure); only their order in time changes.  On one core they all
run here, in the old order.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from cfrl.control.gains import MellingerGains
from cfrl.rl.common.side import Pending, Side
from cfrl.rl.tune.config import EvalConfig, TuneConfig
from cfrl.sim.closed_loop import FlightTrace
from cfrl.sim.models import NamedModel


def warm() -> None:
    """Import what the judging flights and the figures need, before they are asked for."""
    import control  # noqa: F401  (the step-response metrics)

    import cfrl.analysis.error_plots  # noqa: F401
    import cfrl.analysis.plots  # noqa: F401
    import cfrl.sim.pybullet_backend  # noqa: F401


def step_figure(gains: MellingerGains, ev: EvalConfig, named: NamedModel | None,
                others: dict[str, FlightTrace], path: Path) -> tuple[Any, Path]:
    """The tuned set's step test (:func:`cfrl.services.tune_flights.step_test`), then the step figure
    of it beside ``others`` (the default and random-initial sets' step traces)."""
    from cfrl.analysis.plots import plot_tracking
    from cfrl.services.tune_flights import LABELS, step_test

    trace, metrics = step_test(gains, ev, named)
    traces = {LABELS["tuned"]: trace, **{LABELS[k]: t for k, t in others.items()}}
    png = plot_tracking(traces, path, title=f"step {ev.step_size:+g} m along {ev.step_axis}")
    return (trace, metrics), png


def helix_figures(helix: dict[str, FlightTrace], backend: str, folder: Path) -> tuple[Path, Path]:
    """The helix figure and the helix's tracking-error figure of the three sets."""
    from cfrl.analysis.error_plots import plot_tracking_error
    from cfrl.analysis.plots import plot_tracking
    from cfrl.services.tune_flights import LABELS

    traces = {LABELS[k]: t for k, t in helix.items()}
    helix_png = plot_tracking(traces, folder / "helix.png",
                              title=f"helix, {backend}: tuned vs default vs random-initial")
    error_png = plot_tracking_error(traces, folder / "helix_error.png",
                                    title="helix tracking error (position − reference)")
    return helix_png, error_png


def train_and_judge(cfg: TuneConfig, seed: int, base: MellingerGains, named: NamedModel | None,
                    folder: Path, train_progress: Callable[[int, int], None] | None,
                    progress: Callable[[str, int, int], None] | None) -> tuple[Any, dict[str, Any],
                                                                                 tuple[Path, Path, Path]]:
    """Train (:func:`cfrl.rl.tune.train.train`) and judge the tuned, default and random-initial
    sets (:func:`cfrl.services.tune_flights.evaluate`; ``named`` the model they fly, or None for
    ``cfg.eval.backend``); the figures go to ``folder``.  Returns the training result, the
    three :class:`~cfrl.services.tune_flights.SetEvaluation` (tuned, default, random) and the helix,
    helix-error and step figures."""
    from cfrl.rl.tune.train import train
    from cfrl.services.tune_flights import SetEvaluation, evaluate, helix_test

    with Side() as side:
        if side.parallel:
            side.submit(warm)
        pending: dict[str, tuple[MellingerGains, Pending[Any]]] = {
            "default": (base, side.submit(evaluate, base, cfg.eval, named))}

        def on_random(g: MellingerGains) -> None:
            pending["random"] = (g, side.submit(evaluate, g, cfg.eval, named))

        res = train(cfg, seed=seed, progress=train_progress, on_random=on_random)
        if progress is not None:
            progress("evaluate", 0, 3)
        if "random" not in pending or pending["random"][0] != res.random_initial:
            pending["random"] = (res.random_initial, side.submit(evaluate, res.random_initial, cfg.eval,
                                                                  named))
        done = {k: pending[k][1].result() for k in ("default", "random")}
        step = side.submit(step_figure, res.tuned, cfg.eval, named,
                           {k: done[k].step for k in ("default", "random")}, folder / "step.png")
        helix, rmse_m, rmse_3d_m = helix_test(res.tuned, cfg.eval, named)
        (trace, metrics), step_png = step.result()
        ev = {"tuned": SetEvaluation(helix=helix, helix_rmse_m=rmse_m, helix_rmse_3d_m=rmse_3d_m,
                                     step=trace, step_metrics=metrics), **done}
        for i in (1, 2, 3):
            if progress is not None:
                progress("evaluate", i, 3)
        helix_png, error_png = side.submit(helix_figures, {k: e.helix for k, e in ev.items()},
                                           cfg.eval.backend, folder).result()
    return res, ev, (helix_png, error_png, step_png)
