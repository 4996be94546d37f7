"""A whole reference flight of the closed-loop kernel in one compiled call.

A training flight of the gain tuner is some 2500 physics steps of 50 drones; flown as a Python
loop over :meth:`ClosedLoop.command` and :meth:`ClosedLoop.step`, three quarters of its time is
the loop's own per-step overhead (setpoint arrays, ``nan_to_num``, the state's new arrays), not
the compiled controller and physics it calls.  :func:`track` runs that same loop inside numba
(:func:`cfrl.sim.fused.track_steps`): the same compiled ticks and physics step, in the same
order, on the same float64 state, so the flight is the Python loop's to the last bit
(``tests/sim/test_track.py`` flies both).
"""

from __future__ import annotations

import numpy as np

from cfrl.control.setpoint import Mode, Setpoint
from cfrl.geometry import RAD2DEG
from cfrl.model import GRAVITY
from cfrl.sim import fused as _fused
from cfrl.sim.kernel import ClosedLoop, _setpoint_arrays
from cfrl.sim.numpy_backend import NumpyPhysics
from cfrl.sim.state import DroneState


def can_track(loop: ClosedLoop) -> bool:
    """Whether :func:`track` can fly ``loop``: the compiled Mellinger on the compiled numpy
    physics (numba installed and on)."""
    phys = loop.physics
    return (loop.fused and loop.controller == "mellinger" and not loop.scalar
            and not getattr(loop, "_pid_fused", False)
            and isinstance(phys, NumpyPhysics) and phys.fused)


def track(loop: ClosedLoop, ref_p: np.ndarray, ref_v: np.ndarray, ref_a: np.ndarray) -> np.ndarray:
    """Fly ``loop`` through setpoints ``Setpoint(pos=ref_p[k], vel=ref_v[k], acc=ref_a[k])``,
    k = 0 … K−1 (each (K, 3): m, m/s, m/s², shared by every drone), one physics step each,
    the controller's PWM through ``np.nan_to_num``; return the position after each step
    (K, N, 3) m.  ``loop`` is left as the Python loop leaves it (state, controller memory,
    held PWM, tick count, clocks).  Needs :func:`can_track`."""
    if not can_track(loop):
        raise ValueError("track needs the compiled Mellinger on the compiled numpy physics")
    ref_p, ref_v, ref_a = (np.ascontiguousarray(r, dtype=np.float64) for r in (ref_p, ref_v, ref_a))
    steps = ref_p.shape[0]
    sp = Setpoint(pos=ref_p[0], vel=ref_v[0], acc=ref_a[0])
    (_, _, _, sps, _), _ = _setpoint_arrays(sp, loop.n)
    stab = loop.stabs[0]
    if stab.gains is not loop._gains_of:  # as ClosedLoop._command_fused fills them
        for c, name in enumerate(_fused.GAIN_NAMES):
            loop._gains[:, c] = getattr(stab.gains, name)
        loop._gains_of = stab.gains
    phys: NumpyPhysics = loop.physics  # type: ignore[assignment]
    if phys._mp_of is not phys.params:
        phys._mp, phys._mp_of = _fused.model_array(phys.params, phys.n), phys.params
    n = loop.n
    ext = np.ascontiguousarray(np.broadcast_to(np.asarray(phys.external_force, dtype=float), (n, 3)))
    s = phys.state()
    # fresh arrays: a state taken before the flight stays as it was (as the numpy step makes)
    pos, vel, quat, omega, rpm = (np.array(getattr(s, f), dtype=np.float64, order="C")
                                  for f in ("pos", "vel", "quat", "omega", "rpm"))
    out = np.empty((steps, n, 3))
    _fused.track_steps(steps, loop.ticks_per_step, stab.tick_count, ref_p, ref_v, ref_a, sps,
                       _fused.MODE_POSITION if sp.mode == Mode.POSITION else _fused.MODE_HOLD,
                       bool(sp.yaw_rate_mode), bool(sp.thrust_given), loop._gains, loop._mem,
                       _fused.LPF, loop._held, RAD2DEG, phys.dt, phys._mp, phys.aero.ground_effect,
                       phys.aero.drag, ext, pos, vel, quat, omega, rpm, _fused.ROTOR_X,
                       _fused.ROTOR_Y, _fused.YAW_SIGN, GRAVITY, out)
    stab.tick_count += steps * loop.ticks_per_step
    phys._s = DroneState(pos, vel, quat, omega, rpm)
    # the clocks advance step by step, as the loop's repeated additions do
    for _ in range(steps):
        phys.time += phys.dt
        loop.time += loop.dt
    return out
