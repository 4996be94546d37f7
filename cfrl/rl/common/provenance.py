"""What a trained artifact depends on beyond its recipe: software, source commit, CPU, threads.

A manifest's ``software`` block records it, so ``cfrl policies reproduce`` can say what changed
between the machine that made a version and the one remaking it.  TD3 and PPO on the CPU are
deterministic for one build of the code on one machine (same seed, same bytes, at any load);
what moves a result is a change of the code, of a library, or of the maths kernels the CPU
selects (torch picks vectorised kernels by the instructions the CPU has, and sums in another
order with another thread count).
"""

from __future__ import annotations

import json
import platform
import subprocess
from pathlib import Path
from typing import Any

from cfrl import __version__, maths_pin

CPU_FLAGS = ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512_vnni", "amx_tile")
"""The CPU features that change which maths kernels torch and numpy run."""


def source_commit() -> str | None:
    """The git commit the running cfrl was loaded from (``+dirty`` with local changes), or
    None outside a git checkout."""
    here = Path(__file__).resolve().parents[3]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0 or not head.stdout.strip():
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "cfrl"],
                               cwd=here, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def cpu() -> dict[str, Any]:
    """The CPU's model name and which of :data:`CPU_FLAGS` it has (Linux; else the machine)."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = ""
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name":
            model = value.strip()
        elif key.strip() == "flags":
            flags = set(value.split())
            break
    return {"model": model, "machine": platform.machine(), "flags": [f for f in CPU_FLAGS if f in flags]}


def software(torch_threads: int | None = None) -> dict[str, Any]:
    """The ``software`` block of a new manifest: package versions, the source commit, the CPU
    the thread counts torch trains with (``torch_threads``: the learner's own, which it sets
    while it trains; by default the process's, which depends on the cores it may use), and the
    maths kernels the process dispatches (:mod:`cfrl.maths_pin`)."""
    import gymnasium
    import numpy as np
    import stable_baselines3
    import torch

    return {"cfrl": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__, "commit": source_commit(), "cpu": cpu(),
            "torch_threads": torch.get_num_threads() if torch_threads is None else int(torch_threads),
            "torch_interop_threads": torch.get_num_interop_threads(),
            "maths_dispatch": maths_pin.effective()}


def differences(made: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """One line per entry of two ``software`` blocks that differs (an entry the older manifest
    did not record is named as unrecorded)."""
    out = []
    for key in sorted(set(made) | set(now)):
        a, b = made.get(key), now.get(key)
        if key not in made:
            out.append(f"{key}: not recorded when made, now {b}")
        elif a != b:
            out.append(f"{key}: {a} when made, {b} now")
    return out


def beyond_flags(overrides: dict[str, Any] | None) -> dict[str, Any]:
    """The training overrides (learner and env fields a test or a bench sets) that no ``cfrl
    train hover`` flag gives (``max_wall_s`` is ``--max-wall-s``): a version trained with any
    is not remade by its ``reproduce`` line alone.  Values as JSON (others as their text)."""
    extra = {k: v for k, v in (overrides or {}).items() if k != "max_wall_s"}
    return json.loads(json.dumps(extra, default=str))
