"""The Ctrl-C guard and the policy-approach rule (no link needed)."""

from __future__ import annotations

import os
import signal
import time

import pytest

from cfrl.errors import ConfigError
from cfrl.flight.policy_loop import check_flyable
from cfrl.flight.safety import InterruptGuard


def _deliver(sig: int) -> None:
    os.kill(os.getpid(), sig)
    time.sleep(0.05)  # the handler runs in the main thread between bytecodes


@pytest.mark.timeout(10)
def test_first_interrupt_is_a_request_second_stops_at_once():
    before = signal.getsignal(signal.SIGINT)
    with InterruptGuard() as guard:
        _deliver(signal.SIGINT)
        assert guard.requested.is_set() and guard.signal_name == "SIGINT"
        with pytest.raises(KeyboardInterrupt):
            _deliver(signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is before


@pytest.mark.timeout(10)
def test_sigterm_is_treated_like_ctrl_c():
    with InterruptGuard() as guard:
        _deliver(signal.SIGTERM)
        assert guard.requested.is_set() and guard.signal_name == "SIGTERM"


def test_motor_command_policies_are_refused():
    for ok in ("closed-loop", "discrete", "open-loop"):
        check_flyable(ok)
    with pytest.raises(ConfigError, match="a pure-rl policy commands the motors directly"):
        check_flyable("pure-rl")
