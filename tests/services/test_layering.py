"""``cfrl.services`` joins parts and flies nothing itself (issue 26): no kernel, physics,
effects step or population batch is built there; the simulation's loops live in ``cfrl.sim``
and the tasks' use of them in ``cfrl.rl``."""

from __future__ import annotations

import ast
from pathlib import Path

SERVICES = Path(__file__).resolve().parents[2] / "cfrl" / "services"
SIMULATION = {"ClosedLoop", "EffectsLoop", "EffectsStep", "NumpyPhysics", "PybulletPhysics", "make_physics",
              "Actuator", "HoverBatch", "PopulationHoverBatch", "LowLevelBatch", "PopulationLowLevelBatch",
              "fly_episodes"}


def _names_called(tree: ast.AST) -> set[str]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            out.add(f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", ""))
    return out


def test_no_service_builds_or_steps_a_simulation() -> None:
    offenders = {}
    for p in sorted(SERVICES.glob("*.py")):
        hit = _names_called(ast.parse(p.read_text())) & SIMULATION
        if hit:
            offenders[p.name] = sorted(hit)
    assert offenders == {}, offenders


def test_the_check_sees_a_service_that_would() -> None:
    # the walk itself: a service body building a kernel is caught
    src = "def f():\n    from cfrl.sim.kernel import ClosedLoop\n    return ClosedLoop(1, 'pid', g, m)\n"
    tree = ast.parse(src)
    assert "ClosedLoop" in _names_called(tree) & SIMULATION
