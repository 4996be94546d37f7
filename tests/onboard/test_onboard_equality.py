"""The exported C (compiled here with the host gcc) against the Python policy it came from."""

from __future__ import annotations

import numpy as np
import pytest
from onboard_kit import (
    REPO_POLICIES,
    U,
    c_actions,
    compile_policy,
    compiler,
    forward_error_bound,
    ptr,
    record_rollouts,
)

from cfrl.geometry import rotation_matrices
from cfrl.onboard.export import export_onboard
from cfrl.rl.hover.lowlevel_env import actor_observation
from cfrl.rl.hover.lowlevel_policy import load_lowlevel_policy

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (gcc or cc) on PATH")
N_MIN = 10_000
ACTION_TOL = 1e-6
"""The ceiling on |C − Python| per action (8 float32 ulp at 1).  The rigorous worst-case bound
(forward_error_bound, also asserted per entry) is loose, up to ~1.6e-4 on these 64-64 networks,
because it assumes every rounding adds up; rounding errors of a 65-term sum grow like √n·u in
practice (~5e-7 at the pre-activations of size ~1), and a slip in the operation order, a
weight lost to formatting or a wrong index shows at 1e-4 or more, so 1e-6 separates the two.
The measured worst difference is in each message."""


# v10: the rates policy of the calibrated CF2.1 (nanobench-cf21-fwcal), centred on the hover
# command the drone measures at take-off
@pytest.fixture(scope="module", params=["v5", "v6", "v10"])
def exported(request, tmp_path_factory):
    version = request.param
    out = tmp_path_factory.mktemp(f"onboard_{version}")
    summary = export_onboard(version, out / "app", root=REPO_POLICIES)
    policy = load_lowlevel_policy(version, REPO_POLICIES)
    lib = compile_policy(out / "app", out)
    return version, summary, policy, lib, record_rollouts(policy)


def test_c_actions_equal_python_to_float32_rounding(exported) -> None:
    version, _, policy, lib, rec = exported
    assert rec.obs.shape[0] >= N_MIN
    py = policy.act_batch(rec.obs)
    c = c_actions(lib, rec.obs).astype(np.float64)
    diff = np.abs(c - py)
    bound = forward_error_bound(policy.net, rec.obs) + U  # + the float32 action's own rounding
    worst = float(diff.max())
    msg = (f"{version}: {rec.obs.shape[0]} observations, worst |C - Python| {worst:.3g} "
           f"(bound {float(bound.max()):.3g}, ceiling {ACTION_TOL:g})")
    print(msg)
    assert (diff <= bound).all(), msg
    assert worst <= ACTION_TOL, msg


def test_c_observation_equals_actor_observation(exported) -> None:
    version, _, policy, lib, rec = exported
    f = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    # the firmware hands the C float32 state: feed both sides the same float32 values; a
    # position offset exercises the error clip on a few rows
    pos = f(rec.pos + np.where(np.arange(len(rec.pos))[:, None] % 7 == 0, 2.5, 0.0))
    quat, vel, omega, hist = f(rec.quat), f(rec.vel), f(rec.omega), f(rec.history)
    target = f(policy.target)
    py = actor_observation(policy.env, pos.astype(float), rotation_matrices(quat.astype(float)),
                           vel.astype(float), omega.astype(float), hist.astype(float), target.astype(float))
    c = np.zeros_like(py)
    for i in range(len(pos)):
        h = f(hist[i].reshape(-1))
        lib.cfrl_policy_observe(ptr(pos[i]), ptr(target), ptr(quat[i]), ptr(vel[i]), ptr(omega[i]),
                                ptr(h), ptr(c[i]))
    diff = np.abs(c.astype(float) - py.astype(float))
    worst = float(diff.max())
    # a few float32 operations per entry, each within u of values of size <= 1: 1e-6 is ~8 ulp
    msg = f"{version}: {len(pos)} observations, worst |C - Python| {worst:.3g}"
    print(msg)
    assert worst <= 1e-6, msg
    assert np.abs(np.linalg.norm(py[:, :3], axis=1)).max() <= policy.env.pos_clip_m + 1e-6


def test_c_action_mapping_and_history(exported) -> None:
    version, _, policy, lib, rec = exported
    import ctypes

    a = np.ascontiguousarray(policy.act_batch(rec.obs[:2000]), dtype=np.float32)
    if policy.approach == "pure-rl":
        lib.cfrl_policy_motor_pwm.argtypes = [ctypes.POINTER(ctypes.c_float), ctypes.c_float,
                                              ctypes.POINTER(ctypes.c_float)]
        out = np.zeros_like(a)
        for i in range(len(a)):
            lib.cfrl_policy_motor_pwm(ptr(a[i]), policy.hover_pwm, ptr(out[i]))
        py = np.array([policy.motor_pwm(x) for x in a.astype(float)])
        # PWM of ~40000 counts: a float32 ulp there is 0.004
        assert np.abs(out - py).max() <= 0.02, version
    else:
        f32p = ctypes.POINTER(ctypes.c_float)
        lib.cfrl_policy_rate_command.argtypes = [f32p, ctypes.c_float, f32p, f32p]
        thrust = np.zeros(1, dtype=np.float32)
        rates = np.zeros(3, dtype=np.float32)
        for x in a:
            lib.cfrl_policy_rate_command(ptr(x), policy.hover_pwm, ptr(thrust), ptr(rates))
            t_py, r_py = policy.rate_command(x.astype(float))
            assert abs(float(thrust[0]) - t_py) <= 0.02, version
            assert np.abs(rates - r_py).max() <= 1e-4, version
    # the history: newest first, the oldest dropped, as LowLevelPolicy.act keeps it
    h = np.arange(policy.env.history * 4, dtype=np.float32)
    new = np.array([-1, -2, -3, -4], dtype=np.float32)
    lib.cfrl_policy_push_history(ptr(h), ptr(new))
    expect = np.r_[new, np.arange(policy.env.history * 4 - 4, dtype=np.float32)]
    assert (h == expect).all()


def test_closed_loop_c_follows_python(exported) -> None:
    """One flight per side on the same nominal drone: the C flies (its observation, its
    history, its action) and stays on the Python policy's trajectory."""
    version, _, policy, lib, _ = exported
    from cfrl.rl.hover.lowlevel_env import LowLevelBatch

    starts = np.array([[0.5, -0.5, 0.5]])
    py_b = LowLevelBatch(policy.env, n=1, seed=0, randomise=False)
    c_b = LowLevelBatch(policy.env, n=1, seed=0, randomise=False)
    py_b.reset(np.ones(1, bool), starts)
    c_b.reset(np.ones(1, bool), starts)
    hist = np.zeros(policy.env.history * 4, dtype=np.float32)
    obs = np.zeros(policy.env.obs_dim, dtype=np.float32)
    act = np.zeros(4, dtype=np.float32)
    target = np.ascontiguousarray(policy.target, dtype=np.float32)
    for _ in range(200):
        py_b.step(policy.act_batch(py_b.observe()))
        s = c_b.phys.state()
        f = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
        lib.cfrl_policy_observe(ptr(f(s.pos[0])), ptr(target), ptr(f(s.quat[0])), ptr(f(s.vel[0])),
                                ptr(f(s.omega[0])), ptr(hist), ptr(obs))
        lib.cfrl_policy_act(ptr(obs), ptr(act))
        lib.cfrl_policy_push_history(ptr(hist), ptr(act))
        c_b.step(act.astype(float)[None])
    gap = float(np.linalg.norm(py_b.phys.state().pos[0] - c_b.phys.state().pos[0]))
    print(f"{version}: C and Python flights 2 s apart by {gap:.3g} m")
    assert gap < 1e-3, f"{version}: C and Python flights 2 s apart by {gap:.3g} m"
