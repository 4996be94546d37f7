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


def raise_if_failed(summary: dict[str, Any]) -> None:
    """FlightError (exit 7) with the verdict's reason when the flight missed."""
    v = summary.get("verdict")
    if v and not v["passed"]:
        raise FlightError(v["reason"])
