"""The effects step is written once (issue 26): every path that steps a drone through its
identified effects — command, actuator, drag, physics — calls :mod:`cfrl.sim.effects_loop`,
and nothing else in ``cfrl`` steps an actuator or computes drag."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.model import DEFAULT_MODEL
from cfrl.sim.effects import Effects
from cfrl.sim.effects_loop import EffectsStep
from cfrl.sim.kernel import ClosedLoop
from cfrl.sim.state import hover_state

PKG = Path(__file__).resolve().parents[2] / "cfrl"
HOME = {"sim/effects.py", "sim/effects_loop.py"}
"""The effects and their one step; ``sim/effects_batch.py`` (the episode batches) steps through it."""
CALLERS = ["sim/population.py", "sim/replay.py", "rl/tune/env.py", "rl/hover/population_batch.py",
           "rl/hover/lowlevel_population.py", "firmware/body.py"]


def _calls(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            f = node.func
            out.add(f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", ""))
    return out


def test_only_the_effects_loop_steps_an_actuator_or_computes_drag() -> None:
    # battery_model: the voltage only an effects step or a steady-state solve (trim) asks for
    stepping = {"drag_force", "step_one", "battery_model"}
    offenders = {}
    for p in PKG.rglob("*.py"):
        rel = p.relative_to(PKG).as_posix()
        if rel in HOME:
            continue
        hit = _calls(p) & stepping
        if hit:
            offenders[rel] = sorted(hit)
    assert offenders == {}, offenders


def test_every_listed_caller_flies_through_the_effects_loop() -> None:
    for rel in CALLERS:
        text = (PKG / rel).read_text()
        assert "cfrl.sim.effects_loop import" in text or "cfrl.sim.effects_batch import" in text, rel
    assert "cfrl.sim.effects_loop import EffectsStep" in (PKG / "sim/effects_batch.py").read_text()


def test_the_simulated_crazyflie_starts_without_the_kernel() -> None:
    # the twin takes its one-drone effects step from effects_loop; the batched kernel (and
    # numba, about a second of every sim:// drone's start) must stay out of its imports
    import subprocess
    import sys

    code = ("import sys, cfrl.firmware.firmware; "
            "print('numba' in sys.modules, 'cfrl.sim.kernel' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         check=True)
    assert out.stdout.split() == ["False", "False"], out.stdout


def test_drag_is_minus_m_k_v_on_top_of_the_asked_force() -> None:
    # by hand: a drone at rest in the air with its rotors off, moving at 1 m/s along x, a
    # drag k = 2 /s and a push of 0.01 N along y: after one 1 ms step its velocity changes by
    # (−k·v, F/m, −g)·dt (the physics' semi-implicit Euler, no rotor thrust)
    k = 2.0
    loop = ClosedLoop(1, "mellinger", FIRMWARE_DEFAULTS, [DEFAULT_MODEL], ticks_per_step=1)
    s = hover_state(np.array([0.0, 0.0, 1.0]), n=1)
    s.vel[:] = (1.0, 0.0, 0.0)
    s.rpm[:] = 0.0
    loop.set_state(s)
    fx = EffectsStep(loop, [DEFAULT_MODEL], [Effects(drag_k=k)])
    fx.step(np.zeros((1, 4)), vbat=np.array([4.0]), force=np.array([[0.0, 0.01, 0.0]]))
    v = loop.state().vel[0]
    m, dt = DEFAULT_MODEL.mass, loop.dt
    np.testing.assert_allclose(v, [1.0 - k * 1.0 * dt, 0.01 / m * dt, -9.81 * dt], rtol=0, atol=2e-6)
