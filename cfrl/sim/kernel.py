"""The closed-loop kernel: N simulated drones, each the firmware's stabilizer on the physics.

Every simulated flight outside the CRTP firmware runs here: ``fly``/``fly_batch``
(:mod:`cfrl.sim.closed_loop`), real-flight replay and calibration (:mod:`cfrl.sim.replay`),
the gain-tuning env and the hover envs (:mod:`cfrl.rl`).  It runs the simulated firmware's
own loop (:meth:`cfrl.firmware.firmware.Firmware.tick`, as ``stabilizer.c``): every 1 ms tick
one gyro sample is low-pass filtered (80 Hz), the controller runs when its rate divides the
tick (Mellinger on every second tick), and the power distribution gives the PWM; the physics
steps every ``ticks_per_step`` ticks with the PWM of the last tick.  ``ticks_per_step`` 1 is
the firmware on a 1 ms physics step (pybullet's, and the link replay's): a fresh state and
gyro sample every tick.  2 is the firmware on a 2 ms step (the numpy default): both ticks of
a step see the same sample.

Per drone: its own gains (Mellinger), its own airframe constants
(:class:`~cfrl.sim.model_batch.ModelBatch`), its own setpoint (arrays of shape (N, 3) / (N,)
in the :class:`~cfrl.control.setpoint.Setpoint`) and external force.  Rows can be reset to a
new state (:meth:`ClosedLoop.reset`) or frozen by restoring a snapshot (:meth:`snapshot`,
:meth:`restore`), so a batch is N independent flights.

With numba installed the Mellinger's ticks run compiled, drone by drone, in one call per step
(:mod:`cfrl.sim.fused`, the same arithmetic), for one drone as for a batch; without it (or with
``fused=False``) one drone runs the controller on Python floats (``SCALAR``) and a batch on
numpy arrays (``BATCH``).  The PID controller likewise: compiled for the batch
(:mod:`cfrl.control.pid_fused`), else its scalar port, one instance per drone.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cfrl.control import pid_fused
from cfrl.control.batch_gains import BatchGains
from cfrl.control.gains import FIRMWARE_DEFAULTS, MellingerGains
from cfrl.control.mellinger import MellingerState
from cfrl.control.ops import BATCH, SCALAR
from cfrl.control.pid import setpoint_modes
from cfrl.control.pid_params import PidParams
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.control.stabilizer import _ZERO_SETPOINT, KERNEL_CONTROLLERS, Stabilizer
from cfrl.errors import ConfigError
from cfrl.geometry import RAD2DEG, quat_mul
from cfrl.model import CF2X, DEFAULT_MODEL
from cfrl.sim import fused as _fused
from cfrl.sim.aero import AeroOptions
from cfrl.sim.backend import Physics
from cfrl.sim.numpy_backend import NumpyPhysics
from cfrl.sim.state import DroneState

TICK_S = 0.001
"""The firmware's main-loop period, s (1 kHz)."""
_STATE_FIELDS = ("pos", "vel", "quat", "omega", "rpm")

Gains = MellingerGains | Sequence[MellingerGains] | BatchGains


@dataclass
class Recording:
    """States sampled at the start of each physics step and the PWM commanded in it.

    pos, vel (T, N, 3) m, m/s; quat (T, N, 4); omega (T, N, 3) rad/s; pwm (T, N, 4).  With
    ``record=False`` T is 1: the state before the last step.
    """

    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray
    omega: np.ndarray
    pwm: np.ndarray


@dataclass
class Snapshot:
    """Physical state and controller memory of every drone, to restore rows from."""

    state: DroneState
    memory: list[Any]
    """Per-drone controller arrays (a batch), or [the stabilizers] (one drone, or PID)."""

    def where(self, rows: np.ndarray, other: Snapshot) -> Snapshot:
        """A snapshot with the drones selected by ``rows`` (bool (N,)) from ``other``."""
        rows = np.asarray(rows, dtype=bool)
        st = DroneState(*[np.where(rows.reshape(-1, *([1] * (getattr(self.state, f).ndim - 1))),
                                   getattr(other.state, f), getattr(self.state, f))
                          for f in _STATE_FIELDS])
        if self.memory and isinstance(self.memory[0], list):
            stabs = [copy.deepcopy(other.memory[0][i] if r else self.memory[0][i])
                     for i, r in enumerate(rows)]
            return Snapshot(st, [stabs])
        return Snapshot(st, [np.where(_rows_for(rows, a), b, a)
                             for a, b in zip(self.memory, other.memory, strict=True)])


class ClosedLoop:
    """``n`` drones, each a firmware stabilizer flying the physics (see the module notes).

    Args:
        n: drones.
        controller: ``mellinger`` or ``pid`` (the firmware's defaults).
        gains: Mellinger gains, one set or one per drone.
        model: one airframe or one per drone.
        aero: effects beyond rotor thrust (ground effect, rotor drag).
        ticks_per_step: firmware ticks (1 ms each) per physics step, 1 or 2.
        physics: a physics to fly instead of the numpy one (the pybullet backend, n = 1); it
            must step ``ticks_per_step`` ms.
        fused: run the Mellinger (and the numpy physics) compiled (:mod:`cfrl.sim.fused`);
            default: when numba is installed.  ``False`` runs the numpy/Python code.
    """

    def __init__(self, n: int = 1, controller: str = "mellinger", gains: Gains = FIRMWARE_DEFAULTS,
                 model: CF2X | Sequence[CF2X] = DEFAULT_MODEL, aero: AeroOptions | None = None,
                 ticks_per_step: int = 2, physics: Physics | None = None,
                 fused: bool | None = None) -> None:
        if n < 1:
            raise ConfigError("a closed loop needs at least one drone")
        if ticks_per_step not in (1, 2):
            raise ConfigError("ticks_per_step must be 1 (1 ms physics) or 2 (2 ms physics)")
        if controller not in KERNEL_CONTROLLERS:
            raise ConfigError(f"unknown controller {controller!r}; choose pid or mellinger")
        self.n = n
        self.controller = controller
        self.ticks_per_step = ticks_per_step
        self.dt = ticks_per_step * TICK_S
        self.fused = _fused.AVAILABLE if fused is None else bool(fused) and _fused.AVAILABLE
        if physics is None:
            physics = NumpyPhysics(n=n, dt=self.dt, model=model, aero=aero, fused=self.fused)
        elif abs(physics.dt - self.dt) > 1e-12 or physics.n != n:
            raise ConfigError(f"the physics steps {physics.dt} s for {physics.n} drones; "
                              f"the loop needs {self.dt} s for {n}")
        self.physics = physics
        self.scalar = n == 1
        self._slots: list[tuple[Any, str]] = []
        self._pid_fused = False
        if controller == "pid":
            params = PidParams()  # the firmware's defaults, as Stabilizer("pid") has
            self._pid_fused = self.fused and pid_fused.supported(params)
            self.stabs = [] if self._pid_fused else [Stabilizer("pid") for _ in range(n)]
            if self._pid_fused:
                self._pid_prm = pid_fused.param_array(params)
                self._pid_mem = np.zeros((n, pid_fused.MEMORY_COLUMNS))
                self._pid_tick = np.zeros(n, dtype=np.int64)
                self._held = np.zeros((n, 4))
                self._sp_of = None
                self._sp_arrays = ()
        elif self.fused:
            self.scalar = False  # one drone is a batch of one here
            bg = gains if isinstance(gains, BatchGains) else BatchGains(
                [gains] if isinstance(gains, MellingerGains) and n == 1 else gains, n)
            self.stabs = [Stabilizer("mellinger", bg, ops=BATCH)]
            self._init_fused_memory()
        elif self.scalar:
            g = gains if isinstance(gains, MellingerGains) else _one_set(gains)
            self.stabs = [Stabilizer("mellinger", g, ops=SCALAR)]
        else:
            bg = gains if isinstance(gains, BatchGains) else BatchGains(gains, n)
            self.stabs = [Stabilizer("mellinger", bg, ops=BATCH)]
            self._init_batch_memory()
        self.time = 0.0
        """Simulated time since the loop was built, s."""
        self._rows_of: Setpoint | None = None
        self._rows: list[Setpoint] = []

    # --- state -------------------------------------------------------------------------
    def state(self) -> DroneState:
        """The physical state of every drone (the physics' own arrays: copy to keep)."""
        return self.physics.state()

    def set_state(self, state: DroneState) -> None:
        """Put every drone in ``state`` (controller memory kept)."""
        self.physics.reset(state)

    def _init_batch_memory(self) -> None:
        stab = self.stabs[0]
        for f in dataclasses.fields(MellingerState):
            if not isinstance(f.default, float):
                continue  # not memory the controller reads back (a logged value)
            setattr(stab.mel, f.name, np.zeros(self.n))
            self._slots.append((stab.mel, f.name))
        lpf = stab.gyro_lpf_xyz  # the batch filters (N, 3) gyro samples in one pass
        lpf.d1 = np.zeros((self.n, 3))
        lpf.d2 = np.zeros((self.n, 3))
        self._slots += [(lpf, "d1"), (lpf, "d2")]

    def _init_fused_memory(self) -> None:
        # one (N, 16) array the compiled ticks update in place; the controller's fields and
        # the filter's delay elements are views of its columns (restore/reset write into them)
        stab = self.stabs[0]
        self._mem = np.zeros((self.n, _fused.MEMORY_COLUMNS))
        for k, name in enumerate(_fused.MEL_MEMORY):
            setattr(stab.mel, name, self._mem[:, k])
            self._slots.append((stab.mel, name))
        lpf = stab.gyro_lpf_xyz
        lpf.d1, lpf.d2 = self._mem[:, 10:13], self._mem[:, 13:16]
        self._slots += [(lpf, "d1"), (lpf, "d2")]
        self._held = np.zeros((self.n, 4))
        """The PWM of the last controller update, held between updates (N, 4)."""
        self._gains_of: Any = None
        self._gains = np.empty((self.n, len(_fused.GAIN_NAMES)))
        self._sp_of: Setpoint | None = None
        self._sp_arrays: tuple = ()

    def _put(self, obj: Any, attr: str, value: np.ndarray) -> None:
        if self.fused:
            getattr(obj, attr)[...] = value  # a view of the fused memory
        else:
            setattr(obj, attr, value)

    def snapshot(self) -> Snapshot:
        """A copy of every drone's state and controller memory."""
        if self._pid_fused:
            memory: list[Any] = [self._pid_mem.copy(), self._pid_tick.copy()]
        elif self.scalar or self.controller == "pid":
            memory: list[Any] = [copy.deepcopy(self.stabs)]
        else:
            memory = [self._column(getattr(o, a)) for o, a in self._slots]
        return Snapshot(self.physics.state().copy(), memory)

    def restore(self, snap: Snapshot, rows: np.ndarray) -> None:
        """Put the drones selected by ``rows`` (bool (N,)) back as they were in ``snap``."""
        rows = np.asarray(rows, dtype=bool)
        if not rows.any():
            return
        s = self.physics.state()
        merged = [np.where(rows.reshape(-1, *([1] * (getattr(s, f).ndim - 1))),
                           getattr(snap.state, f), getattr(s, f)) for f in _STATE_FIELDS]
        self.physics.reset(DroneState(*merged))
        if self._pid_fused:
            mem, tick = snap.memory
            self._pid_mem[...] = np.where(rows[:, None], mem, self._pid_mem)
            self._pid_tick[...] = np.where(rows, tick, self._pid_tick)
            return
        if self.scalar or self.controller == "pid":
            saved = snap.memory[0]
            for i in np.flatnonzero(rows):
                self.stabs[i] = copy.deepcopy(saved[i])
            return
        for (obj, attr), old in zip(self._slots, snap.memory, strict=True):
            self._put(obj, attr, np.where(_rows_for(rows, old), old, getattr(obj, attr)))

    def reset(self, rows: np.ndarray, state: DroneState) -> None:
        """New flights for the drones selected by ``rows``: their physical state from the
        matching rows of ``state`` (N drones), their controller memory back to power-on."""
        rows = np.asarray(rows, dtype=bool)
        if not rows.any():
            return
        s = self.physics.state()
        merged = [np.where(rows.reshape(-1, *([1] * (getattr(s, f).ndim - 1))),
                           getattr(state, f), getattr(s, f)) for f in _STATE_FIELDS]
        self.physics.reset(DroneState(*merged))
        if self._pid_fused:
            self._pid_mem[rows] = 0.0  # power-on memory; the tick counter runs on
            return
        if self.controller == "pid" or self.scalar:
            for i in np.flatnonzero(rows):
                self.stabs[i].reset()
                for lpf in self.stabs[i].gyro_lpf:
                    lpf.reset()
            return
        for obj, attr in self._slots:
            old = self._column(getattr(obj, attr))
            self._put(obj, attr, np.where(_rows_for(rows, old), 0.0, old))

    def _column(self, v: Any) -> np.ndarray:
        """Per-drone memory as an array with the drone axis first (a copy); some memory
        stays a float until first written (a setpoint rate of 0.0)."""
        a = np.asarray(v, dtype=float)
        return np.broadcast_to(a, (self.n,)).copy() if a.ndim == 0 else a.copy()

    # --- stepping ----------------------------------------------------------------------
    def command(self, sp: Setpoint, pos_error: np.ndarray | None = None,
                vel_error: np.ndarray | None = None,
                att_error: np.ndarray | None = None) -> np.ndarray:
        """Run the stabilizers' ``ticks_per_step`` ticks on the current state; PWM (N, 4).

        ``sp`` is read, not copied, and the PID's per-drone split of it is kept while the
        same object comes again: give a new setpoint rather than changing one in place.
        ``pos_error`` (N, 3) m and ``vel_error`` (N, 3) m/s are the state estimate's errors
        (:mod:`cfrl.sim.estimator`, or a real flight's own): the stabilizers see the true
        position and velocity plus them (None: the truth); ``att_error`` (N, 4) x, y, z, w
        unit quaternions rotate the true attitude into the one they see (``att ⊗ q``, world
        frame).  The gyro stays the truth, as the real gyro is."""
        s = self.physics.state()
        if pos_error is not None or vel_error is not None or att_error is not None:
            q = s.quat if att_error is None else quat_mul(att_error, s.quat)
            s = DroneState(s.pos if pos_error is None else s.pos + pos_error,
                           s.vel if vel_error is None else s.vel + vel_error, q, s.omega, s.rpm)
        if self._pid_fused:
            return self._command_pid_fused(sp, s)
        if self.fused:
            return self._command_fused(sp, s)
        gyro = s.omega * RAD2DEG
        if self.controller == "pid":
            out = np.empty((self.n, 4))
            if sp is not self._rows_of:
                # one setpoint per drone; a replay repeats its setpoint objects, so keep them
                self._rows_of, self._rows = sp, [_row(sp, i, self.n) for i in range(self.n)]
            for i, stab in enumerate(self.stabs):
                spi = self._rows[i]
                p, v, q, g = s.pos[i].tolist(), s.vel[i].tolist(), s.quat[i].tolist(), gyro[i].tolist()
                for _ in range(self.ticks_per_step):
                    pwm = stab.tick(spi, p, v, q, g)
                out[i] = pwm
            return out
        stab = self.stabs[0]
        if self.scalar:
            sp = _row(sp, 0, 1)
            p, v, q, g = s.pos[0].tolist(), s.vel[0].tolist(), s.quat[0].tolist(), gyro[0].tolist()
            for _ in range(self.ticks_per_step):
                pwm = stab.tick(sp, p, v, q, g)
            return np.array([pwm], dtype=float)
        for _ in range(self.ticks_per_step):
            pwm = stab.tick(sp, s.pos, s.vel, s.quat, gyro)
        if all(isinstance(m, np.ndarray) and m.shape == (self.n,) for m in pwm):
            return np.stack(pwm, axis=-1)
        # a stopped motor's command can be a plain 0.0 for the whole batch
        return np.stack([np.broadcast_to(np.asarray(m, dtype=float), (self.n,)) for m in pwm], axis=-1)

    def _command_fused(self, sp: Setpoint, s: DroneState) -> np.ndarray:
        stab = self.stabs[0]
        if sp.mode == Mode.STOP:
            sp = _ZERO_SETPOINT  # as Stabilizer._control: the zeroed setpoint, hold-z branch
        if sp is not self._sp_of:
            # a setpoint of tuples and floats cannot change: keep its arrays while it comes again
            self._sp_arrays, frozen = _setpoint_arrays(sp, self.n)
            self._sp_of = sp if frozen else None
        if stab.gains is not self._gains_of:
            g = stab.gains
            for c, name in enumerate(_fused.GAIN_NAMES):
                self._gains[:, c] = getattr(g, name)
            self._gains_of = g
        mode = (_fused.MODE_POSITION if sp.mode == Mode.POSITION else
                _fused.MODE_MANUAL if sp.mode == Mode.MANUAL else _fused.MODE_HOLD)
        _fused.mellinger_ticks(self.ticks_per_step, stab.tick_count, *self._sp_arrays, mode,
                               bool(sp.yaw_rate_mode), bool(sp.thrust_given), self._gains,
                               _c(s.pos), _c(s.vel), _c(s.quat), s.omega * RAD2DEG, self._mem,
                               _fused.LPF, self._held)
        stab.tick_count += self.ticks_per_step
        return self._held.copy()

    def _command_pid_fused(self, sp: Setpoint, s: DroneState) -> np.ndarray:
        if sp is not self._sp_of:
            # the PID reads a stopped setpoint as all zeros (PidController.update)
            spx = _PID_STOP if sp.mode == Mode.STOP else sp
            (pos, vel, _, scal, rows), frozen = _setpoint_arrays(spx, self.n)
            modes = setpoint_modes(spx)
            m = np.array([modes.x, modes.y, modes.z, modes.roll, modes.pitch, modes.yaw, modes.quat],
                         dtype=np.int64)
            self._sp_arrays = (pos, vel, scal, rows[[0, 1, 3]], m, pid_fused.modes_code(modes),
                               bool(spx.velocity_body))
            self._sp_of = sp if frozen else None
        pid_fused.pid_ticks(self.ticks_per_step, self._pid_tick, *self._sp_arrays, self._pid_prm,
                            pid_fused.FILTERS, pid_fused.D_FILTER_ON, pid_fused.I_LIMITS,
                            _c(s.pos), _c(s.vel), _c(s.quat), s.omega * RAD2DEG, self._pid_mem,
                            self._held)
        return self._held.copy()

    def step(self, sp: Setpoint | None, force: np.ndarray | None = None,
             pwm: np.ndarray | None = None) -> np.ndarray:
        """One physics step: the controller's ticks on setpoint ``sp``, then the physics with
        their PWM; or, with ``pwm`` (N, 4) given, the physics with that PWM and no controller
        (motors commanded directly, or a held command).  ``force`` (N, 3) N world frame is the
        external force during the step (None: as before).  Returns the PWM flown (N, 4)."""
        if pwm is None:
            if sp is None:
                raise ConfigError("a closed-loop step needs a setpoint or a PWM command")
            pwm = self.command(sp)
        if force is not None:
            self.physics.external_force = force
        self.physics.step(pwm)
        self.time += self.dt
        return pwm

    def run(self, steps: int, setpoint: Callable[[int], Setpoint], record: bool = True,
            force: Callable[[int], np.ndarray | None] | None = None) -> Recording:
        """``steps`` physics steps with ``setpoint(k)`` (and ``force(k)``) at step k; the
        states before each step and the PWM flown (see :class:`Recording`)."""
        keep = steps if record else 1
        n = self.n
        rec = Recording(np.empty((keep, n, 3)), np.empty((keep, n, 3)), np.empty((keep, n, 4)),
                        np.empty((keep, n, 3)), np.empty((keep, n, 4)))
        for k in range(steps):
            s = self.physics.state()
            j = k if record else 0
            rec.pos[j], rec.vel[j], rec.quat[j], rec.omega[j] = s.pos, s.vel, s.quat, s.omega
            rec.pwm[j] = self.step(setpoint(k), None if force is None else force(k))
        return rec

    def close(self) -> None:
        self.physics.close()


_PID_STOP = Setpoint(mode=Mode.STOP)


def _setpoint_arrays(sp: Setpoint, n: int) -> tuple[tuple, bool]:
    """``sp`` as the compiled Mellinger reads it: position, velocity, acceleration (N or 1, 3),
    the scalars (N or 1, 7) and the row steps (see :func:`cfrl.sim.fused.mellinger_ticks`);
    and whether ``sp`` holds no arrays (so that it cannot change in place)."""
    out: list[np.ndarray] = []
    rows = np.zeros(4, dtype=np.int64)
    frozen = True
    for c, name in enumerate(("pos", "vel", "acc")):
        v = getattr(sp, name)
        if isinstance(v, np.ndarray):
            frozen = False
            if v.ndim == 2 and v.shape[0] == n:  # one row per drone
                rows[c] = 1
                out.append(_c(v))
                continue
        out.append(np.array(v, dtype=np.float64).reshape(1, 3))
    vals = [getattr(sp, name) for name in _fused.SP_SCALARS]
    if any(isinstance(v, np.ndarray) for v in vals):
        frozen = False
        if any(np.ndim(v) > 0 for v in vals):
            rows[3] = 1
            scal = np.empty((n, len(vals)))
            for c, v in enumerate(vals):
                scal[:, c] = v
            out.append(scal)
            return (*out, rows), frozen
    out.append(np.array([vals], dtype=np.float64))
    return (*out, rows), frozen


def _c(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (itself when it is one)."""
    if a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


def _rows_for(rows: np.ndarray, like: np.ndarray) -> np.ndarray:
    """``rows`` (N,) shaped to broadcast against ``like`` (N, …)."""
    return rows.reshape(-1, *([1] * (like.ndim - 1)))


def _one_set(gains: Gains) -> MellingerGains:
    if isinstance(gains, BatchGains):
        return MellingerGains(**{k: float(getattr(gains, k)[0]) for k in MellingerGains().to_dict()})
    sets = list(gains)
    if len(sets) != 1:
        raise ConfigError(f"{len(sets)} gain sets for 1 drone")
    return sets[0]


def _row(sp: Setpoint, i: int, n: int) -> Setpoint:
    """The setpoint of drone ``i`` when ``sp`` holds per-drone arrays, else ``sp``."""
    changes = {}
    for f in dataclasses.fields(Setpoint):
        v = getattr(sp, f.name)
        if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n and (
                v.ndim == 2 or f.name not in ("pos", "vel", "acc")):
            changes[f.name] = v[i].tolist() if v.ndim == 2 else float(v[i])
    return dataclasses.replace(sp, **changes) if changes else sp
