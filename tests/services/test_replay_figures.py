"""The sim-to-real figures docs/benchmarks.md quotes are what the code flies now.

``bench/results/sim_to_real_fwcal_esterr.json`` records issue 19's verdict (the replay with
each flight's own estimate error, ``nanobench-cf21-fwcal``).  The fast path is deterministic,
so a replay of one of its flights through the service ``cfrl sim replay --fast
--estimate-error`` runs must give that file's figures to rounding: a change to the model, the
kernel, the estimate error or the judged window that moves them fails here, not silently in
the README.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cfrl.realdata import shared_flight
from cfrl.services.realdata import replay

RESULT = Path(__file__).resolve().parents[2] / "bench" / "results" / "sim_to_real_fwcal_esterr.json"


@pytest.mark.timeout(300)
def test_the_slow_circle_replays_to_its_recorded_figures():
    want = json.loads(RESULT.read_text())["replay"]["fast"]["circle"]
    s = replay(shared_flight("circle"), model="nanobench-cf21-fwcal", fast=True, estimate_error=True).summary
    gap = s["gap"]
    assert gap["path_rms_3d_m"] == pytest.approx(want["path_rms_3d_m"], rel=1e-9)
    for a in "xyz":
        assert gap["sim_rmse_m"][a] / gap["real_rmse_m"][a] == pytest.approx(want["ratio"][a], rel=1e-9)
    assert s["window"]["span_s"] == pytest.approx(want["window_s"], abs=1e-9)
