"""The shipped versions that train in about a minute, remade from their own recipes at this
commit as a new user would (``cfrl policies reproduce``, a fresh process): the same bytes.

Issue 30 asks that every shipped version retrain to its bytes at main; the slower ones (the
low-level policies, the population-trained ones) are remade by ``bench/reproduce_shipped.py``
into ``bench/results/reproduce.json``."""

from __future__ import annotations

from pathlib import Path

import pytest

from cfrl.services import reproduce as rp

ROOT = Path(__file__).resolve().parents[2]
FAST_SHIPPED = [("gains", "v6"), ("hover", "v12")]
"""``cfrl tune --sim --config report --seed 0`` and ``cfrl train hover --approach closed-loop
--config fast --seed 0``, both made at main in issue 30's session."""


@pytest.mark.timeout(900)
@pytest.mark.parametrize(("kind", "version"), FAST_SHIPPED)
def test_a_fast_shipped_version_retrains_to_its_own_bytes(kind: str, version: str) -> None:
    s = rp.reproduce(version, kind=kind, root=ROOT / "policies", timeout_s=900)
    assert s["verdict"] == "identical", (s["first_difference"], s["config_differences"],
                                         s["software_differences"])
    assert s["config_differences"] == []
