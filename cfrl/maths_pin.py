"""Pin the maths kernels numpy and torch dispatch to, so a training run computes the same bits
on any x86-64 CPU that has AVX2 and FMA.

Left alone, torch (its own kernels, MKL's BLAS, oneDNN) and numpy choose vectorised kernels by
the instructions the CPU has. An AVX-512 machine then sums in another order and evaluates
``exp``/``sin`` with other polynomials than an AVX2 one, and a training run's learning curve parts
from the first evaluation. This was seen on the issue-30 host: hover v5 and v6 did not remake at
their own commits. The libraries each have a switch that caps the dispatch. This module sets them
once, when cfrl is first imported (before numpy or torch load, which is the only time they are
read):

- ``ATEN_CPU_CAPABILITY=avx2``: torch's own kernels;
- ``MKL_CBWR=AVX2``: MKL's conditional numerical reproducibility, for the matrix products;
- ``ONEDNN_MAX_CPU_ISA=AVX2``: oneDNN;
- ``NPY_DISABLE_CPU_FEATURES=X86_V4 AVX512_ICL AVX512_SPR``: numpy's AVX-512 paths.

On an AVX2 machine these are mostly the kernels it would run anyway, but not all:
``MKL_CBWR=AVX2`` changes MKL's matrix products for some shapes on this project's AMD host
(``cfrl tune``'s result moved; ``docs/reproducibility.md``), while the sample
``tests/test_maths_pin.py`` hashes is unchanged. A variable the user has already set, even to an empty
value, is left as it is: that is the way out. A CPU without AVX2 and FMA gets no pin, because
capping above what it has would make no difference. :func:`effective` says what the running
process actually dispatches; the manifests record it.

What stays outside the guarantee: another version of numpy, torch or MKL; another thread
count (fixed by each learner's config); another CPU architecture (ARM); and a process that
loaded numpy or torch before cfrl.

``CFRL_MATHS_PIN=0`` turns the pinning off for a process. :func:`as_made` builds the environment
that gives a recipe the dispatch its maker recorded (``cfrl policies reproduce`` runs recipes in
it): a version made before the pins existed remakes unpinned, as it was made.
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path
from typing import Any

PINS: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
}
"""The environment each library reads once, when it loads."""

OFF_VARIABLE = "CFRL_MATHS_PIN"
"""Set to ``0`` to leave the dispatch to the libraries (no pin is set)."""


def cpu_has_avx2_fma() -> bool:
    """Whether this is an x86-64 CPU with AVX2 and FMA (read from /proc/cpuinfo on Linux)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "flags":
            flags = set(value.split())
            return {"avx2", "fma"} <= flags
    return False


def pin(environ: dict[str, str] | None = None) -> dict[str, str]:
    """Set each of :data:`PINS` that is not set yet (in ``environ``, default ``os.environ``)
    when the CPU has AVX2 and FMA; returns the ones this call set."""
    env = os.environ if environ is None else environ
    if env.get(OFF_VARIABLE) == "0" or not cpu_has_avx2_fma():
        return {}
    done = {}
    for key, value in PINS.items():
        if key not in env:
            env[key] = value
            done[key] = value
    return done


def effective() -> dict[str, Any]:
    """What this process dispatches: the pinned variables as the libraries saw them, torch's
    CPU capability (if torch is loaded) and whether numpy's AVX-512 paths are on."""
    out: dict[str, Any] = {k: os.environ.get(k) for k in PINS}
    torch = sys.modules.get("torch")
    if torch is not None:
        out["torch_cpu_capability"] = str(torch.backends.cpu.get_cpu_capability())
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__ as targets
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy < 2
        features, targets = {}, []
    # the dispatch targets numpy may pick, not the CPU's flags: AVX512F stays true on an
    # AVX-512 CPU after X86_V4 and the AVX512_* targets are disabled, and nothing dispatches on it
    out["numpy_avx512"] = any(features.get(t) for t in targets if t == "X86_V4" or "512" in t)
    return out


def as_made(recorded: dict[str, Any] | None, environ: dict[str, str]) -> dict[str, str]:
    """A copy of ``environ`` in which a fresh cfrl process dispatches as the maker of a version
    did: each of :data:`PINS` set to the value ``recorded`` (a manifest's ``maths_dispatch``)
    holds, or unset where it holds none, and the pinning turned off so nothing is added. A
    manifest written before the pins existed (``recorded`` None) was made unpinned."""
    env = {k: v for k, v in environ.items() if k not in PINS}
    for key in PINS:
        value = (recorded or {}).get(key)
        if value is not None:
            env[key] = str(value)
    env[OFF_VARIABLE] = "0"
    return env
