"""The chained inputs of the Kalman cross-check and the port's side of it.

A chain is a list of commands, one per call into the filter, as ``estimator_kalman.c``'s task
makes them every 1 ms tick (see ``kalman_crosscheck.py``): ``i`` init, ``a``/``g`` an
accelerometer (g) / gyro (deg/s) sample, ``p`` predict, ``n`` process noise, ``x`` position,
``o`` pose, ``f`` flow, ``t`` ToF, ``z`` finalise, ``e`` externalise and report.  Every value
is float32-representable, so the C (reading ``%f``) and the port see the same numbers.
:func:`run_port` runs a chain through :mod:`cfrl.firmware.kalman_core` and returns, per ``e``,
the 107 numbers the C harness prints: S (9), q (4, w x y z), P (81, row-major), and the
externalised position, velocity, acceleration (g, gravity removed) and quaternion x y z w.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cfrl.firmware.kalman_core import KalmanCore, KalmanParams, SubSampler
from cfrl.firmware.kalman_mm import (
    FlowMeasurement,
    update_with_flow,
    update_with_pose,
    update_with_position,
    update_with_tof,
)

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Cmd:
    """One call: its letter and float32-representable arguments."""

    op: str
    v: tuple[float, ...] = ()

    def line(self) -> str:
        return self.op + "".join(f" {x:.9g}" for x in self.v)


def _f(x: float) -> float:
    return float(np.float32(x))


def chain(n_ticks: int, seed: int) -> list[Cmd]:
    """``n_ticks`` ms of the estimator task over segments (0.2–1.5 s) that switch flying and
    each measurement family on and off; a wandering truth the measurements are drawn from."""
    rng = np.random.default_rng(seed)
    now = 1000
    drag = (0.0, 0.0, 0.0) if seed % 3 != 2 else (0.3, 0.35, 0.2)
    rev = 0.001 if seed % 2 == 0 else 0.0
    init = (_f(rng.normal(0, 0.5)), _f(rng.normal(0, 0.5)), 0.0, _f(rng.uniform(-3, 3)), rev,
            float(now), *drag)
    cmds = [Cmd("i", init)]
    pos = np.array([init[0], init[1], 0.03])
    yaw0 = init[3]
    q = np.array([math.cos(yaw0 / 2), 0.0, 0.0, math.sin(yaw0 / 2)])  # w x y z, the truth
    w = np.zeros(3)
    vel = np.zeros(3)
    tick = 0
    while tick < n_ticks:
        length = int(rng.integers(200, 1500))
        flying = bool(rng.random() < 0.6)
        on = rng.random(4) < (0.6, 0.3, 0.5, 0.6)  # position, pose, flow, tof
        if not on.any():
            on[0] = True
        big_pose = rng.random() < 0.3
        for _ in range(length):
            now += 1
            tick += 1
            w = 0.99 * w + rng.normal(0, 3.0 if flying else 0.3, 3)
            if flying:
                vel = 0.998 * vel + rng.normal(0, 0.01, 3)
                vel[2] -= 0.002 * (pos[2] - 1.0)
                acc = (rng.normal(0, 0.02), rng.normal(0, 0.02), 1.0 + rng.normal(0, 0.05))
            else:
                vel = 0.9 * vel
                acc = (rng.normal(0, 0.005), rng.normal(0, 0.005), 1.0 + rng.normal(0, 0.005))
            pos = pos + vel * 0.001
            wr = w * DEG * 0.001
            a = float(np.linalg.norm(wr))
            if a > 0:
                ax = wr / a
                dq = np.array([math.cos(a / 2), *(ax * math.sin(a / 2))])
                q = np.array([dq[0] * q[0] - dq[1:] @ q[1:],
                              *(dq[0] * q[1:] + q[0] * dq[1:] + np.cross(dq[1:], q[1:]))])
                q /= np.linalg.norm(q)
            cmds.append(Cmd("a", tuple(_f(x) for x in acc)))
            cmds.append(Cmd("g", tuple(_f(x) for x in w)))
            if now % 10 == 0:
                cmds.append(Cmd("p", (float(now), float(flying))))
            cmds.append(Cmd("n", (float(now),)))
            if on[0] and now % 20 == 0:
                m = pos + rng.normal(0, 0.01, 3)
                cmds.append(Cmd("x", (*(_f(x) for x in m), _f(rng.choice([0.01, 0.002, 0.05])))))
            if on[1] and now % 50 == 0:
                m = pos + rng.normal(0, 0.005, 3)
                qm = q + rng.normal(0, 0.002, 4)
                if big_pose:
                    qm[1:] += rng.normal(0, 0.15, 3)
                qm /= np.linalg.norm(qm)
                cmds.append(Cmd("o", (*(_f(x) for x in m), _f(qm[1]), _f(qm[2]), _f(qm[3]),
                                      _f(qm[0]), 0.01, _f(4.5e-3))))
            if on[2] and now % 10 == 0:
                # counts of a body velocity over the height (or random ones), the 10× resolution
                h = max(pos[2], 0.02)
                dpx = round(vel[0] / h * 0.01 * 35 / 0.71674 * 10 + rng.normal(0, 3))
                dpy = round(vel[1] / h * 0.01 * 35 / 0.71674 * 10 + rng.normal(0, 3))
                cmds.append(Cmd("f", (float(dpx), float(dpy), 2.0, 2.0,
                                      _f(0.01 + rng.normal(0, 0.0003)))))
            if on[3] and now % 25 == 0:
                tilt = 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2)
                d = max(pos[2], 0.0) / max(tilt, 0.2) + rng.normal(0, 0.003)
                sd = 0.0025 * (1.0 + math.exp(math.log(0.2 / 0.0025) / 1.5 * (d - 2.5)))
                cmds.append(Cmd("t", (_f(d), _f(sd))))
            cmds.append(Cmd("z"))
            cmds.append(Cmd("e"))
            if tick >= n_ticks:
                break
    return cmds


def run_port(cmds: list[Cmd]) -> np.ndarray:
    """The chain through the port: one row of 107 numbers per ``e``."""
    par = KalmanParams()
    core: KalmanCore | None = None
    acc_s, gyro_s = SubSampler(9.81), SubSampler(DEG)
    acc_latest: tuple[float, ...] = (0.0, 0.0, 0.0)
    gyro_latest: tuple[float, ...] = (0.0, 0.0, 0.0)
    rows: list[list[float]] = []
    for c in cmds:
        v = c.v
        if c.op == "i":
            par = KalmanParams(initial_x=v[0], initial_y=v[1], initial_z=v[2], initial_yaw=v[3],
                               attitude_reversion=v[4], drag_b_x=v[6], drag_b_y=v[7],
                               drag_b_z=v[8])
            core = KalmanCore(par, int(v[5]))
            acc_s = SubSampler(np.float32(9.81))
            gyro_s = SubSampler(np.float32(3.14159265358979) / np.float32(180.0))
            continue
        assert core is not None
        if c.op == "a":
            acc_s.add(*v)
            acc_latest = v
        elif c.op == "g":
            gyro_s.add(*v)
            gyro_latest = v
        elif c.op == "p":
            core.predict(par, acc_s.finalize(), gyro_s.finalize(), int(v[0]), v[1] != 0)
        elif c.op == "n":
            core.add_process_noise(par, int(v[0]))
        elif c.op == "x":
            update_with_position(core, v[:3], v[3])
        elif c.op == "o":
            update_with_pose(core, v[:3], v[3:7], v[7], v[8])
        elif c.op == "f":
            update_with_flow(core, FlowMeasurement(*v), gyro_latest)  # type: ignore[arg-type]
        elif c.op == "t":
            update_with_tof(core, v[0], v[1])
        elif c.op == "z":
            core.finalize()
        elif c.op == "e":
            pos, vel, acc, quat = core.externalize(acc_latest)  # type: ignore[arg-type]
            rows.append([*core.S.tolist(), *core.q.tolist(), *core.P.ravel().tolist(),
                         *pos, *vel, *acc, *quat])
    return np.array(rows, dtype=float)
