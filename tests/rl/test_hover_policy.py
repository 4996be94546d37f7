"""Policy export and loading: numpy actor = SB3 actor, safetensors round trip, refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from safetensors.numpy import load

from cfrl.errors import ArtifactError
from cfrl.rl.common.policy import WEIGHTS_FILE, Mlp, mlp_from_sb3
from cfrl.rl.common.registry import write_version
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.policy import load_policy, policy_manifest
from cfrl.rl.hover.train import make_model
from cfrl.rl.hover.train_config import preset
from cfrl.rl.hover.vec_env import HoverVecEnv


@pytest.mark.parametrize(("approach", "activation"), [
    ("closed-loop", "relu"), ("closed-loop", "tanh"), ("pure-rl", "relu"), ("discrete", "relu"),
    ("discrete", "tanh")])
def test_exported_network_predicts_like_sb3(approach: str, activation: str) -> None:
    env, cfg = preset("fast", approach)
    venv = HoverVecEnv(env, 2, seed=0)
    model = make_model(venv, cfg.replace(buffer_size=1000, activation=activation), seed=0)
    net = mlp_from_sb3(model)
    assert net.hidden == activation
    obs = np.random.default_rng(1).normal(scale=2.0, size=(64, 12)).astype(np.float32)
    want, _ = model.predict(obs, deterministic=True)
    out = net(obs)
    if approach == "discrete":
        assert net.output == "linear" and out.shape == (64, 7)
        np.testing.assert_array_equal(np.argmax(out, axis=1), want)
    else:
        assert net.output == "tanh"
        np.testing.assert_allclose(out, want, atol=1e-5)
    again = Mlp.from_tensors(load(net.to_bytes()), net.output, net.hidden)
    np.testing.assert_array_equal(again(obs), out)


def _write(root: Path, env: HoverEnvConfig, net: Mlp) -> None:
    manifest = {"config": {"env": env.to_dict(), "train": {}},
                "policy": policy_manifest(env, net, hover_pwm=30000.0)}
    write_version("hover", {WEIGHTS_FILE: net.to_bytes()}, manifest, root=root)


def _net(sizes: list[int], output: str = "tanh") -> Mlp:
    rng = np.random.default_rng(0)
    ws = tuple(rng.normal(size=(o, i)).astype(np.float32) for i, o in zip(sizes[:-1], sizes[1:], strict=True))
    return Mlp(ws, tuple(np.zeros(w.shape[0], np.float32) for w in ws), output)


def test_a_network_that_does_not_fit_the_approach_is_refused(tmp_path: Path) -> None:
    _write(tmp_path, HoverEnvConfig(approach="closed-loop"), _net([12, 8, 4]))
    with pytest.raises(ArtifactError, match="does not fit"):
        load_policy("v1", root=tmp_path)


def test_pure_rl_policy_gives_motor_commands(tmp_path: Path) -> None:
    _write(tmp_path, HoverEnvConfig(approach="pure-rl"), _net([12, 8, 4]))
    pol = load_policy("latest", root=tmp_path)
    pwm = pol.motor_pwm(np.zeros(12))
    assert pwm.shape == (4,) and np.all((pwm >= 27000.0) & (pwm <= 33000.0))
    with pytest.raises(ArtifactError):
        pol.setpoint(np.zeros(12))


def test_discrete_policy_moves_by_a_primitive_and_keeps_off_the_floor(tmp_path: Path) -> None:
    _write(tmp_path, HoverEnvConfig(approach="discrete"), _net([12, 8, 7], output="linear"))
    pol = load_policy("v1", root=tmp_path)
    state = np.zeros(12)
    state[2] = 1.0
    step = pol.setpoint(state) - state[:3]
    assert sorted(np.abs(step).tolist())[:2] == [0.0, 0.0]  # one axis at most
    assert np.abs(step).max() in (0.0, pytest.approx(0.05))
    assert pol.setpoint(np.zeros(12))[2] >= pol.env.min_setpoint_z_m


def test_an_episode_does_not_depend_on_the_other_episodes_in_its_batch() -> None:
    """float64 inference: the same start gives the same flight alone or in a batch (to
    rounding: float32 inference differed by 6e-8 in the actions, which grew to centimetres)."""
    from cfrl.rl.hover.eval import rollout

    net = _net([12, 16, 3])
    env = HoverEnvConfig(step_timeout_s=0.2)
    alone = rollout(net, env, np.array([[0.0, 0.0, 1.0]]), 6)[0]
    shared = rollout(net, env, np.array([[0.0, 0.0, 1.0], [1.0, -1.0, 2.0], [0.3, 0.2, 0.5]]), 6)[0]
    np.testing.assert_allclose(alone.pos, shared.pos, rtol=0, atol=1e-12)


def _write_lowlevel(root: Path, env, net: Mlp) -> None:
    from cfrl.rl.hover.lowlevel_policy import lowlevel_manifest

    manifest = {"config": {"env": env.to_dict(), "train": {}},
                "policy": lowlevel_manifest(env, net, hover_pwm=30000.0)}
    write_version("hover", {WEIGHTS_FILE: net.to_bytes()}, manifest, root=root)


def test_one_loader_reads_both_formats_and_keeps_them_apart(tmp_path: Path) -> None:
    # read_stored_policy serves both loaders: each gets its own format's weights, env config
    # and the manifest's hash of the weights file, and refuses the other format's version
    from cfrl.rl.common.artifact import sha256_file
    from cfrl.rl.common.registry import resolve
    from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig
    from cfrl.rl.hover.lowlevel_policy import load_lowlevel_policy

    hover_root, low_root = tmp_path / "h", tmp_path / "l"
    _write(hover_root, HoverEnvConfig(approach="closed-loop"), _net([12, 8, 3]))
    low_env = LowLevelEnvConfig(approach="rates")
    _write_lowlevel(low_root, low_env, _net([low_env.obs_dim, 8, 4]))
    hover, low = load_policy("v1", root=hover_root), load_lowlevel_policy("v1", root=low_root)
    assert hover.net.in_dim == 12 and hover.approach == "closed-loop"
    assert low.net.in_dim == low_env.obs_dim and low.env == low_env and low.hover_pwm == 30000.0
    for pol, root in ((hover, hover_root), (low, low_root)):
        v = resolve("hover", "v1", root)
        assert pol.weights_sha256 == sha256_file(v.path / WEIGHTS_FILE) and pol.version_id == v.id
    with pytest.raises(ArtifactError, match="cfrl-mlp-v1 policy section"):
        load_policy("v1", root=low_root)
    with pytest.raises(ArtifactError, match="cfrl-lowlevel-v1 policy section"):
        load_lowlevel_policy("v1", root=hover_root)


def test_a_lowlevel_network_that_does_not_fit_is_refused(tmp_path: Path) -> None:
    from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig
    from cfrl.rl.hover.lowlevel_policy import load_lowlevel_policy

    env = LowLevelEnvConfig(approach="pure-rl")
    _write_lowlevel(tmp_path, env, _net([env.obs_dim + 1, 8, 4]))
    with pytest.raises(ArtifactError, match="does not fit the pure-rl approach"):
        load_lowlevel_policy("v1", root=tmp_path)


def test_weights_export_is_the_same_bytes_every_time_and_reads_as_safetensors(tmp_path: Path) -> None:
    """The same network exports to the same bytes (so the same sha256 and version id), in this
    process and in a fresh one (a hash map's iteration order changes between processes), and
    safetensors' own reader reads it back: tensors bit-exact, the metadata complete."""
    import subprocess
    import sys

    from safetensors import safe_open
    from safetensors.numpy import load

    from cfrl.rl.common.policy import FORMAT, Mlp

    rng = np.random.default_rng(3)
    shapes = [(8, 5), (2, 8)]
    net = Mlp(tuple(rng.normal(size=s).astype(np.float32) for s in shapes),
              tuple(rng.normal(size=s[0]).astype(np.float32) for s in shapes), "tanh", "relu")
    blobs = {net.to_bytes() for _ in range(20)}
    assert len(blobs) == 1
    blob = blobs.pop()
    np.savez(tmp_path / "net.npz", **net.tensors())
    code = ("import sys, numpy as np; from cfrl.rl.common.policy import Mlp; "
            f"t = dict(np.load({str(tmp_path / 'net.npz')!r})); "
            "sys.stdout.buffer.write(Mlp.from_tensors(t, 'tanh', 'relu').to_bytes())")
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, check=True, timeout=60).stdout
    assert other == blob
    back = load(blob)
    assert set(back) == set(net.tensors())
    assert all(np.array_equal(back[k], v) for k, v in net.tensors().items())
    (tmp_path / "w.safetensors").write_bytes(blob)
    with safe_open(str(tmp_path / "w.safetensors"), "np") as st:
        assert st.metadata() == {"format": FORMAT, "output": "tanh", "hidden": "relu"}


def test_a_policy_trained_to_climb_first_climbs_straight_off_the_floor_in_flight(tmp_path: Path) -> None:
    # the flight's setpoint (policy_loop) follows the env's rule: below climb_below_m the
    # horizontal part of the move is dropped, above it the move is the network's
    _write(tmp_path, HoverEnvConfig(climb_below_m=0.05), _net([12, 8, 3]))
    pol = load_policy("v1", root=tmp_path)
    floor = np.zeros(12)
    floor[2] = 0.01
    move = pol.delta(floor)
    assert move[:2].tolist() == [0.0, 0.0]
    air = floor.copy()
    air[2] = 0.5
    full = pol.act(air) * pol.action_scale
    np.testing.assert_allclose(pol.delta(air), full)
    assert np.abs(full[:2]).max() > 0.0
