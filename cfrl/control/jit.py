"""numba's ``njit``, when numba is installed: the compiled controller and physics loops use it.

``AVAILABLE`` is False without numba or with ``CFRL_NUMBA=0`` in the environment; the callers
then run their numpy/Python code (same results), and ``njit`` returns the function unchanged.
"""

from __future__ import annotations

import os
from typing import Any

try:
    if os.environ.get("CFRL_NUMBA", "1") == "0":
        raise ImportError("disabled by CFRL_NUMBA=0")
    from numba import njit

    AVAILABLE = True
except ImportError:
    AVAILABLE = False

    def njit(*args: Any, **kwargs: Any) -> Any:  # type: ignore[no-redef]
        """The function itself (never called compiled: AVAILABLE is False)."""
        return args[0] if args and callable(args[0]) else (lambda f: f)


__all__ = ["AVAILABLE", "njit"]
