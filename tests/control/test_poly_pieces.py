"""The helix as uploadable poly4d pieces: exact where a quintic can be, within a millimetre
of the helix, and what the firmware's planner evaluates from cflib's bytes."""

from __future__ import annotations

import numpy as np
import pytest
from cflib.crazyflie.mem.trajectory_memory import Poly4D

from cfrl.control.poly_pieces import MAX_PIECES, evaluate, fit_pieces
from cfrl.control.trajectories import Helix
from cfrl.errors import ConfigError
from cfrl.firmware.pptraj import Piecewise


def _quintic(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # x = t^5 - 2 t^3 + t, y = 0.3 t^2, z = 1 - 0.1 t^4: every quintic Hermite piece of it is it
    t = np.asarray(t, dtype=float)
    pos = np.stack([t**5 - 2 * t**3 + t, 0.3 * t**2, 1 - 0.1 * t**4], axis=-1)
    vel = np.stack([5 * t**4 - 6 * t**2 + 1, 0.6 * t, -0.4 * t**3], axis=-1)
    acc = np.stack([20 * t**3 - 12 * t, 0.6 + 0 * t, -1.2 * t**2], axis=-1)
    return pos, vel, acc


def test_a_quintic_is_reproduced_to_rounding() -> None:
    pieces, err = fit_pieces(_quintic, 1.7, "q")
    assert len(pieces) == 4 and err < 1e-12
    t = np.linspace(0, 1.7, 101)
    assert np.abs(evaluate(pieces, t) - _quintic(t)[0]).max() < 1e-12
    assert all(np.all(p.coeffs[:, 6:] == 0) and np.all(p.coeffs[3] == 0) for p in pieces)


@pytest.mark.parametrize("duration", [4.0, 10.0])
def test_the_report_helix_uploads_within_a_micrometre_and_the_firmware_flies_those_bytes(
        duration: float) -> None:
    helix = Helix(duration=duration)
    pieces, err = fit_pieces(helix.sample, duration, "helix")
    # half-second pieces; the Hermite remainder bounds each axis of the circle by
    # |f^(6)| max|t^3 (t - h)^3| / 6! = r w^6 (h/2)^6 / 720 = r (w h)^6 / 46080 (w = 2 pi /
    # duration rad/s, h = 0.5 s; z is linear, exact): 1.5 um per axis for the 4 s lap
    bound = np.sqrt(2) * 0.3 * (2 * np.pi / duration * 0.5) ** 6 / 46080
    assert len(pieces) == round(duration / 0.5) and err <= bound
    # cflib's own packing, read back as the firmware's planner reads its memory
    mem = b"".join(Poly4D(p.duration_s, *(Poly4D.Poly([float(v) for v in p.coeffs[i]])
                                          for i in range(4))).pack() for p in pieces)
    assert len(mem) == 132 * len(pieces)
    flown = Piecewise.from_memory(mem, 0, len(pieces), t_begin=2.0, timescale=1.0, reversed_=False)
    t = np.linspace(0.0, duration, 57)
    on_board = np.array([flown.eval(2.0 + ti)[0][:3] for ti in t])
    # float32 coefficients: within 10 um of the helix
    assert np.abs(on_board - helix.sample(t)[0]).max() < 1e-5
    vel = np.array([flown.eval(2.0 + ti)[1][:3] for ti in t])
    assert np.abs(vel - helix.sample(t)[1]).max() < 1e-3


def test_a_helix_too_fast_for_the_memory_is_refused() -> None:
    # 20 turns in 60 s on 31 pieces: each piece spans 0.65 of a turn, which no quintic follows
    with pytest.raises(ConfigError, match=r"does not fit the drone's trajectory memory: 31 pieces "
                                          r"depart from it by \d+\.\d mm"):
        fit_pieces(Helix(radius=0.5, turns=20, duration=60.0).sample, 60.0, "the helix")
    assert MAX_PIECES == 4096 // 132
