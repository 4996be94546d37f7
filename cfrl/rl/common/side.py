"""A second process beside a training job, for the work that does not wait on the learner.

A job such as ``cfrl tune --sim`` learns on one core; the flights that judge a fixed gain set
(the firmware defaults, the random-initial set) and the plots need nothing from the learner
and can run on the host's other core meanwhile.  :class:`Side` is that core: one worker
process (``spawn``, as :mod:`cfrl.rl.common.runner`'s pool: forking a parent that runs a
progress-bar thread can copy a held lock into the child) that runs the calls it is given in
the order given.  A call's result is what the same call returns in the job's own process:
every call carries all it needs (module-level functions, picklable arguments, no global
random generator), so where it runs changes when it finishes, never what it returns.

On a single core (or with ``workers=0``) there is no second process: each call runs in the
job's process when its result is first asked for, so the job does what it did before.

Ctrl-C belongs to the job: a terminal sends SIGINT to the whole process group, and a worker
that raised KeyboardInterrupt would print its own traceback under the job's one line.  The
worker is started with SIGINT blocked (a blocked signal stays blocked through exec, so it
covers the worker's start-up too) and ignores it; the job ends it on the way out, after the
call it is running.
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from multiprocessing import get_context
from typing import Any, Generic, TypeVar

from cfrl.rl.common.runner import local_cores

R = TypeVar("R")
_SIGINT = {signal.SIGINT}


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def _sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread meanwhile: a process started now starts with it blocked."""
    if not hasattr(signal, "pthread_sigmask"):  # not on Windows: no signal masks there
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGINT)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class Pending(Generic[R]):
    """A call's result, computed beside the job (a future) or here when first asked for."""

    def __init__(self, future: Future[R] | None, call: Callable[[], R] | None = None) -> None:
        self._future = future
        self._call = call
        self._done = False
        self._value: R | None = None

    def result(self) -> R:
        """The call's return value (its exception, raised here)."""
        if self._future is not None:
            return self._future.result()
        if not self._done:
            assert self._call is not None
            self._value, self._done, self._call = self._call(), True, None
        return self._value  # type: ignore[return-value]


class Side:
    """One worker process beside the job; use as a context manager (it ends the worker).

    ``workers`` 1 starts the process when the host has a second core; 0 never does
    (every call then runs in this process when its result is asked for)."""

    def __init__(self, workers: int = 1) -> None:
        self._pool: ProcessPoolExecutor | None = None
        if workers > 0 and local_cores() > 1:
            self._pool = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"),
                                             initializer=_ignore_sigint)

    @property
    def parallel(self) -> bool:
        """Whether calls run in a second process."""
        return self._pool is not None

    def submit(self, fn: Callable[..., R], *args: Any) -> Pending[R]:
        """Run ``fn(*args)`` beside the job (``fn`` module-level, the arguments picklable)."""
        if self._pool is None:
            return Pending(None, lambda: fn(*args))
        with _sigint_blocked():  # the first call starts the worker
            return Pending(self._pool.submit(fn, *args))

    def close(self) -> None:
        """End the worker (calls not started are dropped)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> Side:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
