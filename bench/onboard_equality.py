"""The exported onboard C against the Python policy: ``bench/results/onboard_equality.json``.

For each shipped low-level version (v5 rates, v6 pure-rl, v10 rates on the calibrated CF2.1):
export the app, compile ``src/policy.c`` with the host gcc (-O2 -std=c11 -ffp-contract=off),
and on the observations of the policy's own rollouts in its training env (``--drones``
randomised drones × ``--steps`` control steps, the env's start draws; by default 640 × 160 =
102 400, issue 29's "100 000 recorded observations") compare the C action with
``LowLevelPolicy.act_batch`` and the C observation with ``actor_observation``.  The same
helpers as tests/onboard/ (one definition of the check).

    nice -n 19 python bench/onboard_equality.py
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from onboard_kit import REPO_POLICIES, c_actions, compile_policy, ptr, record_rollouts  # noqa: E402
from results_io import write_result  # noqa: E402

from cfrl.geometry import rotation_matrices  # noqa: E402
from cfrl.onboard.export import export_onboard  # noqa: E402
from cfrl.rl.hover.lowlevel_env import actor_observation  # noqa: E402
from cfrl.rl.hover.lowlevel_policy import load_lowlevel_policy  # noqa: E402


def measure(version: str, work: Path, drones: int, steps: int) -> dict:
    summary = export_onboard(version, work / version, root=REPO_POLICIES)
    policy = load_lowlevel_policy(version, REPO_POLICIES)
    lib = compile_policy(work / version, work / version)
    rec = record_rollouts(policy, n=drones, steps=steps)
    act_diff = np.abs(c_actions(lib, rec.obs).astype(float) - policy.act_batch(rec.obs))
    f = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
    pos, quat, vel, omega, hist = f(rec.pos), f(rec.quat), f(rec.vel), f(rec.omega), f(rec.history)
    target = f(policy.target)
    py = actor_observation(policy.env, pos.astype(float), rotation_matrices(quat.astype(float)),
                           vel.astype(float), omega.astype(float), hist.astype(float), target.astype(float))
    c = np.zeros_like(py)
    for i in range(len(pos)):
        lib.cfrl_policy_observe(ptr(pos[i]), ptr(target), ptr(quat[i]), ptr(vel[i]), ptr(omega[i]),
                                ptr(f(hist[i].reshape(-1))), ptr(c[i]))
    obs_diff = np.abs(c.astype(float) - py.astype(float))
    return {"version": version, "id": summary["id"], "approach": summary["approach"],
            "observations": int(rec.obs.shape[0]),
            "worst_action_diff": float(act_diff.max()),
            "mean_action_diff": float(act_diff.mean()),
            "worst_observation_diff": float(obs_diff.max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, default=640, help="randomised drones per rollout batch")
    ap.add_argument("--steps", type=int, default=160, help="control steps each")
    ap.add_argument("--versions", nargs="+", default=["v5", "v6", "v10"])
    a = ap.parse_args()
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        rows = {v: measure(v, Path(tmp), a.drones, a.steps) for v in a.versions}
    for r in rows.values():
        print(f"{r['version']} ({r['approach']}): {r['observations']} observations, worst action "
              f"difference {r['worst_action_diff']:.3g}, worst observation difference "
              f"{r['worst_observation_diff']:.3g}")
    write_result("onboard_equality", {
        "source": f"the policy's own rollouts in its training env ({a.drones} randomised drones x "
                  f"{a.steps} steps)",
        "compiler_flags": "-O2 -std=c11 -ffp-contract=off", **rows}, load_before=load)


if __name__ == "__main__":
    main()
