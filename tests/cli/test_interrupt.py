"""Ctrl-C in `cfrl train hover` and `cfrl tune --sim` (SIGINT to the whole process group, as
a terminal sends it): one line "interrupted; nothing written", exit 130, no version folder
and no temporary folder left under policies/."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# A terminal's Ctrl-C reaches a *foreground* job, whose SIGINT a shell has set to its default.
# This suite may itself run as a background job of a non-interactive shell (`.ci/run &`, a CI
# runner), where POSIX has SIGINT set to SIG_IGN; that disposition survives fork and exec, and a
# Python started with SIGINT ignored never installs its KeyboardInterrupt handler, so the job
# would ignore the signal.  The child is therefore started as a shell starts a foreground job:
# SIGINT back to its default, then exec.
_AS_FOREGROUND = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
                  "os.execv(sys.argv[1], sys.argv[1:])")


def _interrupt_when(argv: list[str], marker: str, tmp_path: Path) -> tuple[int, str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "CFRL_POLICIES": str(tmp_path / "policies"),
           "CFRL_CONFIG": str(tmp_path / "empty.toml")}
    (tmp_path / "empty.toml").write_text("")
    cmd = [sys.executable, "-c", _AS_FOREGROUND, sys.executable, "-m", "cfrl.cli.main", "-v", *argv]
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    assert proc.stderr is not None
    seen: list[str] = []
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:  # wait for the job to say it has started training
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if marker in line:
            break
    else:
        proc.kill()
        raise AssertionError(f"no {marker!r} within 90 s: {''.join(seen)}")
    time.sleep(0.5)  # the job has said its learning loop runs: Ctrl-C lands in the work itself
    os.killpg(proc.pid, signal.SIGINT)
    _, rest = proc.communicate(timeout=60)
    return proc.returncode, rest


@pytest.mark.timeout(180)
@pytest.mark.parametrize("argv,marker", [
    (["train", "hover", "--approach", "closed-loop", "--config", "fast"], "training hover: loop running"),
    (["tune", "--sim", "--config", "fast"], "tuning: loop running"),
], ids=["train", "tune"])
def test_ctrl_c_says_nothing_written_and_exits_130(argv: list[str], marker: str, tmp_path: Path) -> None:
    rc, err = _interrupt_when(argv, marker, tmp_path)
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith(("INFO", "WARNING", "DEBUG"))]
    assert rc == 130, err
    assert lines == ["interrupted; nothing written"], err
    root = tmp_path / "policies"
    left = [p for p in root.rglob("*")] if root.exists() else []
    assert all(p.is_dir() and not any(p.iterdir()) for p in left), left  # no version, no temp folder
