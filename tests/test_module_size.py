"""No module in ``cfrl/`` is over 500 lines (issue 26, "big units"): a module that grows past it
is split along its seams into small single-purpose modules, as the recorder (``log_writer`` and
``recorder``), the MCAP walk (``mcap_records``, ``mcap_index``, ``mcap_scan``) and the registry
(``artifact``, ``pinning``, ``registry``) were."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "cfrl"
LIMIT = 500

EXCEPTIONS = {
    "cfrl/firmware/catalog.py": "the simulated firmware's parameter and log tables, one line per firmware "
                                "variable as the firmware has them: data, not logic, and kept whole so "
                                "it reads against the firmware's own groups",
}
"""Modules allowed over the limit, each with its reason."""


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def test_no_cfrl_module_is_over_500_lines() -> None:
    over = {rel: n for p in sorted(PKG.rglob("*.py"))
            if (rel := p.relative_to(ROOT).as_posix()) not in EXCEPTIONS and (n := _lines(p)) > LIMIT}
    assert over == {}, f"over {LIMIT} lines (split them along their seams): {over}"


def test_each_exception_names_a_module_that_exists() -> None:
    # An exception for a module that was renamed or removed is stale: drop it with the module.
    missing = [rel for rel in EXCEPTIONS if not (ROOT / rel).is_file()]
    assert missing == []
    assert all(why.strip() for why in EXCEPTIONS.values())
