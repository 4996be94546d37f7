"""The mirror symmetries of the low-level hover task, as signed permutations of the actor's
observation and the action (the actor's symmetry loss; the critic is not symmetrised).

A Crazyflie in X configuration is mirror-symmetric about its body x–z and y–z planes. The
motors sit at M1 front-right, M2 rear-right, M3 rear-left and M4 front-left, with M1 and M3
spinning counter-clockwise (:class:`cfrl.model.CF2X`), and ``ixx == iyy``. Reflecting the
world through y → −y (S = diag(1, −1, 1)) maps a flight onto another flight:

- position error and velocity go to S·e and S·v;
- the attitude goes to S·R·S, and the body rates, an axial vector, to −S·ω;
- motor M1 swaps with M4 and M2 with M3. Each pair spins in opposite directions, which is what
  makes the yaw torque flip sign with ω_z.

x → −x is the same with M1↔M2 and M3↔M4. For ``rates`` the action is a thrust and body rates:
thrust stays and the rates go to −S·ω. ``tests/rl/test_lowlevel_symmetry.py`` steps the
physics from a state and from its mirror image and checks that the two flights stay mirror
images.

Why it matters: a policy that is itself symmetric cannot settle beside the target. At zero
error, level and still, its four motor commands are equal under both mirrors, so it puts no
torque on the drone there. The PPO learner adds a loss that pulls the actor towards that
symmetry (``symmetry_weight``; Mittal et al., "Symmetry considerations for learning
task-symmetric robot policies", 2024). The shipped v6 settled 3.9 cm from its target along x
(a fixed point, from every start alike).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig

MOTOR_MIRROR: dict[str, tuple[int, int, int, int]] = {"x": (1, 0, 3, 2), "y": (3, 2, 1, 0)}
"""Motor index each motor takes its command from under the mirror through x → −x or y → −y."""
AXIS_SIGN: dict[str, np.ndarray] = {"x": np.array([-1.0, 1.0, 1.0]), "y": np.array([1.0, -1.0, 1.0])}
"""The diagonal of S for each mirror."""


@dataclass(frozen=True)
class SignedPermutation:
    """``v' = v[..., index] * sign``: one linear mirror map on a batch of row vectors."""

    index: np.ndarray
    sign: np.ndarray

    def __call__(self, v: np.ndarray) -> np.ndarray:
        return v[..., self.index] * self.sign


def _vector(s: np.ndarray, offset: int, axial: bool) -> tuple[list[int], list[float]]:
    """A 3-vector at ``offset``: S·v, or −S·v for an axial vector."""
    return [offset, offset + 1, offset + 2], list(-s if axial else s)


def _action(cfg: LowLevelEnvConfig, mirror: str, offset: int) -> tuple[list[int], list[float]]:
    """An action (4 numbers) at ``offset``: motors permuted (pure-rl), or thrust kept and body
    rates mapped as an axial vector (rates)."""
    if cfg.approach == "pure-rl":
        return [offset + i for i in MOTOR_MIRROR[mirror]], [1.0] * 4
    idx, sign = _vector(AXIS_SIGN[mirror], offset + 1, axial=True)
    return [offset, *idx], [1.0, *sign]


def observation_mirror(cfg: LowLevelEnvConfig, mirror: str) -> SignedPermutation:
    """The mirror map of :func:`cfrl.rl.hover.lowlevel_env.actor_observation`'s layout: error 3,
    rotation matrix 9 (row-major), velocity 3, body rate 3, then ``history`` actions."""
    s = AXIS_SIGN[mirror]
    index: list[int] = []
    sign: list[float] = []
    for part in (_vector(s, 0, False),
                 ([3 + 3 * i + j for i in range(3) for j in range(3)],
                  [float(s[i] * s[j]) for i in range(3) for j in range(3)]),
                 _vector(s, 12, False), _vector(s, 15, True),
                 *(_action(cfg, mirror, 18 + 4 * k) for k in range(cfg.history))):
        index += part[0]
        sign += part[1]
    return SignedPermutation(np.asarray(index), np.asarray(sign, dtype=np.float32))


def action_mirror(cfg: LowLevelEnvConfig, mirror: str) -> SignedPermutation:
    """The mirror map of an action."""
    idx, sign = _action(cfg, mirror, 0)
    return SignedPermutation(np.asarray(idx), np.asarray(sign, dtype=np.float32))
