"""The evaluation loop every hover approach shares (``rl.hover.eval.fly_episodes``), on a batch
whose motion is written out by hand: each action moves the drone 0.1 m along x in 0.02 s."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cfrl.rl.hover.eval import fly_episodes

DX, PERIOD = 0.1, 0.02


class LineBatch:
    """Episodes on the x axis: position += DX per action; an episode past ``crash_x`` has
    crashed (terminates); reward 1 per step, ``info["other"]`` 2 per step."""

    def __init__(self, starts: np.ndarray, target: np.ndarray, crash_x: float = 10.0) -> None:
        self.pos = starts.copy()
        self.target, self.crash_x = target, crash_x
        self.time_s = np.zeros(len(starts))
        self.phys = SimpleNamespace(state=lambda: SimpleNamespace(pos=self.pos))

    def step(self, actions: np.ndarray):
        self.pos = self.pos + np.asarray(actions)[:, None] * np.array([DX, 0.0, 0.0])
        self.time_s = self.time_s + PERIOD
        dist = np.linalg.norm(self.pos - self.target, axis=1)
        term = self.pos[:, 0] > self.crash_x
        k = len(self.pos)
        return self.pos.copy(), np.ones(k), term, np.zeros(k, bool), {"distance_m": dist,
                                                                      "other": np.full(k, 2.0)}


def test_metrics_of_episodes_that_arrive_crash_and_stay():
    target = np.array([0.0, 0.0, 1.0])
    starts = np.array([[-0.5, 0.0, 1.0], [0.8, 0.0, 1.0], [0.0, 0.0, 1.0]])
    batch = LineBatch(starts, target, crash_x=1.05)
    # episode 0 flies +x and passes the target after 5 actions; episode 1 flies +x into the
    # crash line after 3; episode 2 stays put on the target
    actor = lambda obs: np.array([1.0, 1.0, 0.0])  # noqa: E731
    eps = fly_episodes(batch, starts, starts, target, actor, steps=8, arrive_m=0.05)
    a, b, c = eps
    assert a.time_to_reach_s == pytest.approx(5 * PERIOD) and a.steps == 8 and not a.crashed
    assert a.final_distance_m == pytest.approx(0.3)
    assert b.crashed and b.steps == 3 and b.time_to_reach_s is None
    # the crashed episode's trace holds its last point: x = 0.8 + 3·0.1
    np.testing.assert_allclose(b.pos[-1], [1.1, 0.0, 1.0])
    assert b.t[-1] == pytest.approx(3 * PERIOD)
    assert c.time_to_reach_s == 0.0 and c.final_distance_m == 0.0
    assert a.reward_per_step == b.reward_per_step == 1.0
    assert a.t.shape == (9,) and a.pos.shape == (9, 3)


def test_reward_choice_and_settling_end():
    target = np.array([0.0, 0.0, 1.0])
    starts = np.array([[0.0, 0.0, 1.0]])
    eps = fly_episodes(LineBatch(starts, target), starts, starts, target, lambda o: np.zeros(1),
                       steps=50, arrive_m=0.05, settle_steps=4,
                       reward_of=lambda r, info: info["other"])
    # inside from the start: settled after 4 consecutive actions inside
    assert eps[0].steps == 4 and eps[0].reward_per_step == 2.0
