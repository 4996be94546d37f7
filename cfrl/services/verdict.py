"""A flight's verdict: whether the drone did what the operator asked, judged after it landed.

A flight that flew and landed safely can still have missed: a hover that ends off its target,
a helix tracked worse than the operator's bar.  The summary carries ``verdict``
(``{"passed": bool, "reason": str, ...}``) so a script reads it from ``--json``; the CLI
prints the results first, then exits 7 (:class:`~cfrl.errors.FlightError`) with the reason
on one line when it failed (:func:`raise_if_failed`).
"""

from __future__ import annotations

import math
from typing import Any

from cfrl.errors import ConfigError, FlightError

HELIX_MAX_RMSE_M = 0.10
"""The helix commands' default ``--max-rmse``, m: a third of the report's 0.3 m helix radius.
A drone tracking its own estimate worse than that on any axis did not fly the helix (the
tuned and firmware gain sets track it to millimetres on both airframes, a Flow deck's drift
included, which this RMSE against the drone's own estimate does not see); such a flight must
not exit 0 just because it landed.  ``--max-rmse`` raises or lowers it."""


def check_threshold(value: float | None, option: str, lo: float = 0.0, hi: float = 10.0) -> None:
    """A verdict threshold (m) must be finite and in (``lo``, ``hi``]; ConfigError otherwise."""
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
            or not lo < value <= hi:
        raise ConfigError(f"{option} must be a finite number in ({lo:g}, {hi:g}] m, got {value!r}")


def hover_verdict(final_distance_m: float, tolerance_m: float) -> dict[str, Any]:
    """Passed when the drone ended within ``tolerance_m`` of its target."""
    ok = math.isfinite(final_distance_m) and final_distance_m <= tolerance_m
    reason = "" if ok else (f"missed the target: ended {100 * final_distance_m:.1f} cm from it, more "
                            f"than the {100 * tolerance_m:g} cm tolerance (--tolerance)")
    return {"passed": ok, "reason": reason, "tolerance_m": tolerance_m}


def rmse_verdict(rmse_m: dict[str, float], max_rmse_m: float | None) -> dict[str, Any] | None:
    """Passed when every axis's tracking RMSE (m) is at most ``max_rmse_m``; None without a bar."""
    if max_rmse_m is None:
        return None
    over = {a: v for a, v in rmse_m.items() if not (math.isfinite(v) and v <= max_rmse_m)}
    reason = "" if not over else ("tracking RMSE above the --max-rmse bar of "
                                  f"{1000 * max_rmse_m:g} mm: "
                                  + ", ".join(f"{a} {1000 * v:.1f} mm" for a, v in over.items()))
    return {"passed": not over, "reason": reason, "max_rmse_m": max_rmse_m}


STEP_HOLD_FRACTION = 0.10
"""How far from its target a step may end, as a fraction of the step: a step that ends more
than a tenth of its size away (5 cm of the report's 0.5 m step) was not held."""

STEP_HOLD_FLOOR_M = 0.02
"""The least end tolerance, m, for small steps: the Mellinger's slow position integral leaves
a drone centimetres off its target a few seconds after any step (the CF2X on its current gains
ended 0.7–1.6 cm off 4 s after z steps of 0.05–0.5 m, the calibrated CF2.1 on v5 0.2–0.8 cm),
which is the gains' steady state, not a step that was not flown."""


def step_verdict(result: dict[str, Any], max_rmse_m: float | None) -> dict[str, Any]:
    """A step test's verdict, always given: the response must reach the step (python-control
    has a rise time, 10 % to 90 %, only for a response that gets to 90 % of it) and end within
    :data:`STEP_HOLD_FRACTION` of it, at least :data:`STEP_HOLD_FLOOR_M` (``final_error_m``, m,
    signed; ``hold_m`` in the verdict); with ``max_rmse_m`` also
    every axis's RMSE (m) against the step reference, as :func:`rmse_verdict`.  ``result``:
    the step's summary (``rise_time_s``, ``peak``, ``axis``, ``size_m``, ``final_error_m``,
    ``rmse_m``)."""
    size = abs(float(result["size_m"]))
    off = float(result["final_error_m"])
    hold = max(STEP_HOLD_FRACTION * size, STEP_HOLD_FLOOR_M)
    missed = []
    if not math.isfinite(float(result["rise_time_s"])):
        missed.append(f"never reached 90 % of it (its peak was {100 * float(result['peak']):.0f} %)")
    if not (math.isfinite(off) and abs(off) <= hold):
        missed.append(f"ended {100 * off:+.1f} cm from its target, more than the {100 * hold:.3g} cm "
                      "it may end off")
    reasons = [f"the {result['size_m']:+g} m step along {result['axis']} " + " and ".join(missed)] \
        if missed else []
    bar = rmse_verdict(result["rmse_m"], max_rmse_m)
    if bar is not None and not bar["passed"]:
        reasons.append(bar["reason"])
    return {"passed": not reasons, "reason": "; ".join(reasons), "max_rmse_m": max_rmse_m,
            "hold_m": hold}


def raise_if_failed(summary: dict[str, Any]) -> None:
    """FlightError (exit 7) with the verdict's reason when the flight missed."""
    v = summary.get("verdict")
    if v and not v["passed"]:
        raise FlightError(v["reason"])
