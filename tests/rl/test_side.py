"""The worker beside a job (:mod:`cfrl.rl.common.side`): calls run in a second process when the
host has a second core, in this one (when first asked for) when it has not."""

from __future__ import annotations

import os
import signal

import pytest

from cfrl.rl.common import side as side_mod
from cfrl.rl.common.side import Side


def _pid_and(x: int) -> tuple[int, int]:
    return os.getpid(), 2 * x


def _interrupted() -> tuple[bool, str]:
    """The worker's SIGINT: blocked from its start, and ignored should it come unblocked."""
    blocked = signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
    signal.pthread_sigmask(signal.SIG_UNBLOCK, [signal.SIGINT])
    os.kill(os.getpid(), signal.SIGINT)
    return blocked, "still running"


def _fail() -> None:
    raise ValueError("from the worker")


def test_calls_run_in_a_second_process_in_order(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(side_mod, "local_cores", lambda: 2)
    with Side() as side:
        assert side.parallel
        pending = [side.submit(_pid_and, i) for i in range(4)]
        got = [p.result() for p in pending]
    assert [v for _, v in got] == [0, 2, 4, 6]
    pids = {pid for pid, _ in got}
    assert len(pids) == 1 and os.getpid() not in pids


def test_a_worker_error_is_raised_where_the_result_is_asked_for(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(side_mod, "local_cores", lambda: 2)
    with Side() as side:
        p = side.submit(_fail)
        with pytest.raises(ValueError, match="from the worker"):
            p.result()


@pytest.mark.parametrize("cores, workers", [(1, 1), (2, 0)])
def test_without_a_second_core_calls_run_here_when_asked_for(monkeypatch: pytest.MonkeyPatch,
                                                             cores: int, workers: int) -> None:
    monkeypatch.setattr(side_mod, "local_cores", lambda: cores)
    ran: list[int] = []

    def record(x: int) -> int:  # a local function: it could not be sent to a process
        ran.append(x)
        return x + 1

    with Side(workers) as side:
        assert not side.parallel
        p = side.submit(record, 1)
        assert ran == []  # not yet: the job goes on as before until it needs the result
        assert p.result() == 2 and p.result() == 2 and ran == [1]  # once


def test_ctrl_c_is_the_job_s_not_the_worker_s(monkeypatch: pytest.MonkeyPatch) -> None:
    # a terminal's Ctrl-C reaches the whole process group; the job handles it, not the worker
    monkeypatch.setattr(side_mod, "local_cores", lambda: 2)
    with Side() as side:
        assert side.submit(_interrupted).result() == (True, "still running")
