"""Checks of numeric command options, made before anything connects or flies."""

from __future__ import annotations

import math
from collections.abc import Iterable

from cfrl.errors import ConfigError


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
