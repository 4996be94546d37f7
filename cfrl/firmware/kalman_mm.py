"""The measurement models of the firmware's Kalman filter that the simulated decks serve.

Ports of ``mm_position.c`` (external position: motion capture, Lighthouse crossing beams),
``mm_pose.c`` (external pose), ``mm_flow.c`` and ``mm_tof.c`` (Flow deck v2), float32 as
in :mod:`cfrl.firmware.kalman_core`.  Units: m, m/s, the quaternion x, y, z, w; the flow
measurement in the PMW3901's accumulated counts (the firmware reads "10× the motion pixels",
``FLOW_RESOLUTION``), its ``dt`` s and the latest gyro in deg/s, as the firmware passes them.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ParamSpec, TypeVar

import numpy as np

from cfrl.firmware.kalman_core import D0, DIM, F32, PX, PY, KalmanCore, X, Z

P = ParamSpec("P")
T = TypeVar("T")
FLOW_RESOLUTION = F32(0.10)
NPIX = F32(35.0)
THETAPIX = F32(0.71674)
PI_F = F32(3.14159265358979)  # CMSIS arm_math.h PI, as the firmware's DEG_TO_RAD uses it
DEG_TO_RAD = PI_F / F32(180.0)
TOF_CONE_HALF = DEG_TO_RAD * (F32(15.0) / F32(2.0))


@dataclass
class FlowMeasurement:
    """``flowMeasurement_t``: accumulated counts x/y, their std devs (counts), ``dt`` s."""

    dpixelx: float
    dpixely: float
    std_x: float
    std_y: float
    dt: float


@dataclass
class FlowLog:
    """``kalman_pred``: the flow model's last predicted and measured counts (pixels/frame)."""

    pred_nx: float = 0.0
    pred_ny: float = 0.0
    meas_nx: float = 0.0
    meas_ny: float = 0.0


def _quiet(f: Callable[P, T]) -> Callable[P, T]:
    """Run ``f`` without numpy's floating-point warnings: a non-finite measurement (a CRTP
    pose of NaN) makes a NaN state silently, as the C does."""

    @functools.wraps(f)
    def run(*args: P.args, **kwargs: P.kwargs) -> T:
        with np.errstate(all="ignore"):
            return f(*args, **kwargs)

    return run


def _unit(i: int) -> np.ndarray:
    h = np.zeros(DIM, dtype=F32)
    h[i] = 1
    return h


@_quiet
def update_with_position(core: KalmanCore, pos: tuple[float, float, float], std_dev: float) -> None:
    """``kalmanCoreUpdateWithPosition``: three scalar updates of x, y, z."""
    for i in range(3):
        core.scalar_update(_unit(X + i), F32(pos[i]) - core.S[X + i], F32(std_dev))


@_quiet
def update_with_pose(core: KalmanCore, pos: tuple[float, float, float],
                     quat: tuple[float, float, float, float], std_pos: float,
                     std_quat: float) -> None:
    """``kalmanCoreUpdateWithPose``: position as :func:`update_with_position`, then the
    attitude error (small-angle, ``2/w`` times the residual quaternion's vector part) as three
    scalar updates of D0, D1, D2."""
    for i in range(3):
        core.scalar_update(_unit(X + i), F32(pos[i]) - core.S[X + i], F32(std_pos))
    # q_residual = q_measured ⊗ q_ekf⁻¹ (math3d.h qqmul, qinv), in x, y, z, w
    qx, qy, qz, qw = (F32(v) for v in quat)
    w0, x0, y0, z0 = core.q[0], core.q[1], core.q[2], core.q[3]
    px, py, pz, pw = -x0, -y0, -z0, w0
    rx = qw * px + qz * py - qy * pz + qx * pw
    ry = -qz * px + qw * py + qx * pz + qy * pw
    rz = qy * px - qx * py + qw * pz + qz * pw
    rw = -qx * px - qy * py - qz * pz + qw * pw
    s = F32(2.0) / rw
    err = (s * rx, s * ry, s * rz)
    for i in range(3):
        core.scalar_update(_unit(D0 + i), err[i], F32(std_quat))


@_quiet
def update_with_flow(core: KalmanCore, flow: FlowMeasurement, gyro_deg: tuple[float, float, float],
                     deck_pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
                     log: FlowLog | None = None) -> None:
    """``kalmanCoreUpdateWithFlow``: the counts the camera should see from the body velocity
    over the height (saturated at 0.1 m) and the body rates, with the lever arm of the deck
    at ``deck_pos`` (m, body; ``flowdeck.flowdeckPos_*``); two scalar updates."""
    S, R = core.S, core.R
    wx, wy, wz = (F32(g) * DEG_TO_RAD for g in gyro_deg)
    fx, fy, fz = (F32(v) for v in deck_pos)
    z_g = F32(0.1) if S[Z] < F32(0.1) else S[Z]
    vx = S[PX] + (wy * fz - wz * fy)
    vy = S[PY] + (wz * fx - wx * fz)
    dt = F32(flow.dt)
    r22 = R[2, 2]
    k = NPIX * dt / THETAPIX
    pred_x = (dt * NPIX / THETAPIX) * ((vx * r22 / z_g) - wy)
    meas_x = F32(flow.dpixelx) * FLOW_RESOLUTION
    hx = np.zeros(DIM, dtype=F32)
    hx[Z] = k * ((r22 * vx) / (-z_g * z_g))
    hx[PX] = k * (r22 / z_g)
    core.scalar_update(hx, meas_x - pred_x, F32(flow.std_x) * FLOW_RESOLUTION)
    # the second update uses the velocity and height read before the first, as the C does
    pred_y = (dt * NPIX / THETAPIX) * ((vy * r22 / z_g) + wx)
    meas_y = F32(flow.dpixely) * FLOW_RESOLUTION
    hy = np.zeros(DIM, dtype=F32)
    hy[Z] = k * ((r22 * vy) / (-z_g * z_g))
    hy[PY] = k * (r22 / z_g)
    core.scalar_update(hy, meas_y - pred_y, F32(flow.std_y) * FLOW_RESOLUTION)
    if log is not None:
        log.pred_nx, log.pred_ny = float(pred_x), float(pred_y)
        log.meas_nx, log.meas_ny = float(meas_x), float(meas_y)


@_quiet
def update_with_tof(core: KalmanCore, distance: float, std_dev: float) -> bool:
    """``kalmanCoreUpdateWithTof``: the down-range ``distance`` (m) against the height over
    the cosine of the tilt less half the 15° cone; skipped (False) when tilted more than
    about 84° or upside down."""
    r22 = core.R[2, 2]
    if not (abs(float(r22)) > 0.1 and r22 > 0):
        return False
    angle = F32(abs(F32(math.acos(r22)))) - TOF_CONE_HALF
    if angle < 0:
        angle = F32(0.0)
    c = F32(math.cos(angle))
    predicted = core.S[Z] / c
    h = np.zeros(DIM, dtype=F32)
    h[Z] = F32(1) / c
    core.scalar_update(h, F32(distance) - predicted, F32(std_dev))
    return True
