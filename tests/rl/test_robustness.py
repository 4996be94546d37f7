"""The robustness sweep: its rows and figure, the wind reaching the episodes, batching and
parallel execution (processes, Ray) changing nothing."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from robustness_kit import write_proportional_policy

from cfrl.errors import ArtifactError, ConfigError
from cfrl.rl.hover.eval import rollout
from cfrl.rl.hover.policy import HoverPolicy, load_policy
from cfrl.rl.hover.robustness import SweepConfig, evaluate_group, parse_magnitudes, plan, sweep
from cfrl.rl.hover.wind import with_disturbance
from cfrl.services.robustness import robustness_job
from cfrl.sim.disturbances import StepDisturbance

ROWS = {"policy", "axis", "magnitude_n", "reward_per_step", "final_distance_m"}
# short closed-loop steps and episodes: the sweep is about the machinery and the wind's
# effect, which shows within a dozen actions
SMALL = SweepConfig(axes=("x", "z"), magnitudes_n=(0.0, 0.06), episodes=2, steps=12)


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    r = tmp_path_factory.mktemp("policies")
    write_proportional_policy(r, gain=20.0, step_timeout_s=0.1)
    write_proportional_policy(r, gain=8.0, step_timeout_s=0.1)
    return r


@pytest.fixture(scope="module")
def policies(root: Path) -> list[tuple[str, HoverPolicy]]:
    return [("v1", load_policy("v1", root)), ("v2", load_policy("v2", root))]


@pytest.fixture(scope="module")
def serial(policies: list[tuple[str, HoverPolicy]]):
    return sweep(policies, SMALL, workers=1)


def _same(a, b) -> None:
    assert [p.row() for p in a] == [p.row() for p in b]
    for p, q in zip(a, b, strict=True):
        np.testing.assert_array_equal(p.pos, q.pos)


def test_magnitudes_parse_as_lists_and_inclusive_ranges() -> None:
    assert parse_magnitudes("0:0.1:0.02") == (0.0, 0.02, 0.04, 0.06, 0.08, 0.1)
    assert parse_magnitudes("0, 0.05,0.1") == (0.0, 0.05, 0.1)
    assert parse_magnitudes("-0.02:0.02:0.02") == (-0.02, 0.0, 0.02)
    for bad in ("0:0.1", "0:0.1:0", "0.1:0:0.01", "a,b", "", "0:2:1"):
        with pytest.raises(ConfigError):
            parse_magnitudes(bad)


def test_sweep_rows_cover_every_policy_axis_and_magnitude(serial) -> None:
    rows = [p.row() for p in serial]
    assert len(rows) == 2 * 2 * 2
    assert all(ROWS <= set(r) for r in rows)
    assert [(r["policy"], r["axis"], r["magnitude_n"]) for r in rows] == [
        (p, a, m) for p in ("v1", "v2") for a in ("x", "z") for m in (0.0, 0.06)]
    for r in rows:
        assert r["episodes"] == 2 and r["steps"] == 12 and r["crashed"] == 0


GAINS = {"v1": 20.0, "v2": 8.0}  # the proportional policies of the ``root`` fixture


def test_rows_are_the_report_s_reward_worked_from_the_flown_path(policies) -> None:
    """Reward per step and final distance recomputed from each point's flown positions with
    the report's equation r = −‖pos + Δ − target‖² and the policy's own law
    Δ = 0.05 m · tanh(gain · (target − pos)) — written out here, not taken from the env."""
    one = dataclasses.replace(SMALL, episodes=1)
    target = np.array([0.0, 0.0, 1.0])
    for p in sweep(policies, one, workers=1):
        pos = p.pos  # (steps + 1, 3): where each action was taken, then the end
        assert pos.shape == (13, 3)
        aim = pos[:-1] + 0.05 * np.tanh(GAINS[p.policy] * (target - pos[:-1]))
        hand = -np.mean(np.sum((aim - target) ** 2, axis=1))
        # float32 observations (pos rounded to 6e-8 relative) are all that separates the two
        assert p.reward_per_step == pytest.approx(hand, rel=1e-5), (p.policy, p.axis, p.magnitude_n)
        assert p.final_distance_m == pytest.approx(np.linalg.norm(pos[-1] - target), rel=1e-12)


def test_the_wind_changes_what_the_sweep_measures(serial) -> None:
    by = {(p.policy, p.axis, p.magnitude_n): p for p in serial}
    for pol in ("v1", "v2"):
        calm, x_wind = by[(pol, "x", 0.0)], by[(pol, "x", 0.06)]
        # 0.06 N along +x is three times what a 5 cm step pulls with (kp_xy·Δ = 0.02 N):
        # the drone is carried downwind, away from the target above the origin
        assert x_wind.pos[-1, 0] > calm.pos[-1, 0] + 0.05
        assert x_wind.final_distance_m > calm.final_distance_m
        # without wind the zero-magnitude points of both axes are the same flight
        np.testing.assert_array_equal(calm.pos, by[(pol, "z", 0.0)].pos)


def test_a_batched_group_equals_each_magnitude_flown_alone(policies) -> None:
    label, pol = policies[0]
    group = plan([(label, pol)], SMALL)[0]
    together = evaluate_group(group)
    for j, m in enumerate(group.magnitudes_n):
        env = with_disturbance(pol.env.replace(max_steps=12), StepDisturbance(group.axis, m), 12)
        alone = rollout(pol.act_batch, env, group.starts, 12, group.arrive_m)
        assert together[j].reward_per_step == pytest.approx(np.mean([r.reward_per_step for r in alone]),
                                                            rel=1e-12)
        np.testing.assert_allclose(together[j].pos, alone[0].pos, rtol=0, atol=1e-12)


def test_parallel_processes_give_the_serial_results(policies, serial) -> None:
    _same(sweep(policies, SMALL, workers=2), serial)


def test_ray_gives_the_serial_results(policies, serial, root: Path, monkeypatch) -> None:
    # a real local Ray runtime (Ray is in [dev]: this must run, not skip, in `make test`)
    import ray  # noqa: F401
    one = dataclasses.replace(SMALL, axes=("x",))
    want = [p for p in serial if p.axis == "x"]
    got = sweep(policies, one, ray_address="local", ray_env={"CFRL_POLICIES": str(root)})
    _same(got, want)


def test_smoke_job_writes_the_figure_and_records_the_policies(root: Path, tmp_path: Path) -> None:
    png = tmp_path / "rob.png"
    res = robustness_job(["v1", "v2"], axes="x,xyz", magnitudes="0,0.04", episodes=1, steps=6, plot=png,
                         workers=1, root=root)
    s = res.summary
    assert png.read_bytes()[:4] == b"\x89PNG" and s["plot"] == str(png)
    assert len(s["results"]) == 2 * 2 * 2 and s["executor"] == "serial"
    assert [p["policy"] for p in s["policies"]] == ["v1", "v2"]
    assert all(p["trained_with_disturbance"] is None for p in s["policies"])
    assert s["sweep"]["magnitudes_n"] == [0.0, 0.04] and s["sweep"]["axes"] == ["x", "xyz"]


def test_a_gain_set_other_than_the_trained_one_is_refused(tmp_path: Path) -> None:
    write_proportional_policy(tmp_path, extra={"gains": {"id": "firmware", "sha256": "0" * 64}})
    with pytest.raises(ArtifactError, match="not the one it was trained with"):
        robustness_job(["v1"], axes="x", magnitudes="0", episodes=1, steps=2, workers=1, root=tmp_path)
