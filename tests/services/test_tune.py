"""The tuning job: a short run writes a complete, loadable, verified version."""

from __future__ import annotations

import json

import pytest
import yaml

from cfrl.control.gains import NAMED_SETS, from_mapping, load_file
from cfrl.errors import ArtifactError
from cfrl.rl.common import artifact, registry
from cfrl.rl.common.td3 import TD3Config
from cfrl.rl.tune.config import EvalConfig, TuneConfig, TuneEnvConfig
from cfrl.services.tune import PAPER_STEP, list_gain_versions, show_gain_version, tune_sim

# A few short flights: enough to exercise every stage of the job, not to tune anything.
TINY = TuneConfig(
    name="tiny",
    env=TuneEnvConfig(defaults="firmware", flight_s=0.4),
    td3=TD3Config(timesteps=8, n_envs=4, learning_starts=4, batch_size=8),
    eval=EvalConfig(helix_duration=2.0, step_settle_s=0.5, step_duration_s=2.0),
    why="test",
)
FILES = {"gains.json", "cfclient.yaml", "report.json", "report.md", "helix.png", "helix_error.png",
         "step.png", "actor.safetensors"}
METRICS = {"rise_time_s", "settling_time_s", "overshoot", "peak"}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two runs with the same seed into one fresh policies root (v1 and v2)."""
    root = tmp_path_factory.mktemp("policies")
    phases = []
    first = tune_sim(TINY, seed=5, root=root, progress=lambda p, d, n: phases.append((p, d, n)))
    second = tune_sim(TINY, seed=5, root=root)
    return root, first, second, phases


def test_short_run_writes_a_complete_verified_version(runs):
    root, first, _, _ = runs
    s = first.summary
    assert s["version"] == "v1" and first.path == root / "gains" / "v1"
    manifest = artifact.verify(first.path)
    assert set(manifest["files"]) == FILES
    for key in ("config", "seed", "timesteps", "wall_s", "defaults", "software", "gains_sha256"):
        assert key in manifest
    assert manifest["config"]["td3"]["actor_arch"] == [50, 50]
    assert manifest["seed"] == 5 and manifest["timesteps"] == 8 and manifest["defaults"] == "firmware"
    assert manifest["software"]["cfrl"] and manifest["wall_s"] > 0
    assert manifest["defaults_params"] == NAMED_SETS["firmware"].to_params()


def test_version_loads_as_a_gain_set_everywhere(runs):
    root, first, _, _ = runs
    ident, gains, sha = registry.resolve_gains("v1", root)
    assert ident == "gains/v1" and sha == first.summary["gains_sha256"]
    assert gains == from_mapping(first.summary["gains"])  # the twelve over the firmware set
    raw = json.loads((first.path / registry.GAINS_FILE).read_text())
    assert set(raw) == set(NAMED_SETS["firmware"].to_params())  # flat ctrlMel.* names
    assert load_file(first.path / "cfclient.yaml") == gains
    doc = yaml.safe_load((first.path / "cfclient.yaml").read_text())
    assert doc["type"] == "persistent_param_state"


def _reference_text() -> str:
    """The report the project follows (its LaTeX source), beside the checkout."""
    import os
    from pathlib import Path

    name = "000_4055d5b42070b078.txt"
    here = Path(__file__).resolve().parents[2]
    for d in (os.environ.get("CFRL_REFERENCE"), here.parent / "shared" / "reference",
              here.parents[1] / "shared" / "reference"):
        if d and (Path(d) / name).is_file():
            return (Path(d) / name).read_text()
    raise AssertionError(f"the report {name} is not beside the checkout; set $CFRL_REFERENCE")


def test_paper_step_table_is_the_report_s():
    import re

    text = _reference_text()
    table = text[text.index("Step Response Characteristics"):]
    rows = {}
    for label, key in (("Rise Time", "rise_time_s"), ("Settling Time", "settling_time_s"),
                       ("Overshoot", "overshoot"), ("Peak", "peak")):
        cells = re.search(label + r"[^&]*&\s*([\d.]+)\s*&\s*([\d.]+)\s*&\s*([\d.]+)", table)
        assert cells, label
        rows[key] = [float(c) for c in cells.groups()]  # random, tuned, default
    for i, name in enumerate(("random", "tuned", "default")):
        assert {k: PAPER_STEP[name][k] for k in rows} == {k: v[i] for k, v in rows.items()}, name


def test_summary_and_report_tables_are_the_flights_own(runs):
    from physics_kit import crossing_metrics

    from cfrl.control.trajectories import Helix, Step
    from cfrl.sim.closed_loop import fly

    _, first, _, _ = runs
    s = first.summary
    ev = TINY.eval
    sets = {"tuned": from_mapping(s["gains"]), "default": NAMED_SETS["firmware"]}
    for name, gains in sets.items():
        # the report's helix flown again, its error computed by hand
        tr = fly(Helix(radius=ev.helix_radius, height=ev.helix_height, duration=ev.helix_duration),
                 gains=gains, backend=ev.backend)
        err = tr.pos - tr.ref
        for i, a in enumerate("xyz"):
            assert s["helix_rmse_m"][name][a] == pytest.approx(float((err[:, i] ** 2).mean()) ** 0.5,
                                                               rel=1e-9)
        # the step read by hand from the flown samples: one 2 ms tick
        st = fly(Step(start=(0.0, 0.0, 0.5), axis=2, size=ev.step_size, t_step=ev.step_settle_s,
                      duration=ev.step_settle_s + ev.step_duration_s), gains=gains, backend=ev.backend)
        k = st.t >= ev.step_settle_s
        hand = crossing_metrics(st.t[k] - ev.step_settle_s, st.pos[k, 2], 0.5, 0.5 + ev.step_size)
        assert s["step"][name]["rise_time_s"] == pytest.approx(hand["rise_time_s"], abs=0.0021)
        assert s["step"][name]["peak"] == pytest.approx(hand["peak"], abs=1e-9)
    assert set(s["step"]["random"]) == METRICS
    rep = json.loads((first.path / "report.json").read_text())
    assert rep["step"] == s["step"] and rep["helix_rmse_m"] == s["helix_rmse_m"]
    assert rep["paper_step"] == PAPER_STEP
    assert len(rep["curve"]) == TINY.td3.timesteps // TINY.td3.n_envs  # one row per batch of flights
    md = (first.path / "report.md").read_text()
    rise = s["step"]["tuned"]["rise_time_s"]
    assert "| rise time (s) |" in md and f"{rise:.3f}" in md and "![helix](helix.png)" in md


def test_progress_reports_training_and_evaluation(runs):
    *_, phases = runs
    # TD3 flies n_envs flights per step until the budget: 4 then 8 of 8; then the three sets
    per = TINY.td3.n_envs
    train = [p for p in phases if p[0] == "train"]
    want = list(range(per, TINY.td3.timesteps + 1, per))
    assert [d for _, d, _ in train][-len(want):] == want
    assert all(n == TINY.td3.timesteps for *_, n in train)
    assert [p for p in phases if p[0] == "evaluate"][-3:] == [("evaluate", i, 3) for i in (1, 2, 3)]


def test_same_seed_same_gains_and_the_next_run_is_v2(runs):
    _, first, second, _ = runs
    assert second.summary["version"] == "v2"
    assert second.summary["gains"] == first.summary["gains"]
    a = (first.path / registry.GAINS_FILE).read_bytes()
    assert a == (second.path / registry.GAINS_FILE).read_bytes()


def test_list_and_show(runs):
    root, first, _, _ = runs
    rows = list_gain_versions(root)
    assert [r["version"] for r in rows] == ["v1", "v2"] and all(r["valid"] for r in rows)
    shown = show_gain_version("v1", root)
    assert shown["gains"]["kp_xy"]["value"] == first.summary["gains"]["kp_xy"]
    assert shown["gains"]["kp_xy"]["default"] == NAMED_SETS["firmware"].kp_xy
    assert shown["step"] == first.summary["step"]


def test_tampered_gain_file_fails_its_sha256_check(tmp_path, runs):
    import shutil

    root, first, _, _ = runs
    copy = tmp_path / "policies"
    shutil.copytree(root, copy)
    gfile = copy / "gains" / "v1" / registry.GAINS_FILE
    data = json.loads(gfile.read_text())
    data["ctrlMel.kp_xy"] = 1.0  # a plausible, in-bounds edit: only the hash can catch it
    gfile.write_text(json.dumps(data))
    with pytest.raises(ArtifactError, match=r"gains\.json fails its sha256 check"):
        registry.resolve_gains("v1", copy)
    rows = list_gain_versions(copy)
    assert rows[0]["valid"] is False and "sha256" in rows[0]["error"] and rows[1]["valid"]
    with pytest.raises(ArtifactError):
        show_gain_version("v1", copy)


def test_judging_beside_the_learner_writes_the_bytes_of_judging_after_it(tmp_path, monkeypatch):
    """The defaults' and random-initial set's flights and the figures made in a second process
    while TD3 trains (cfrl.services.tune_side) are those made in turn in the job's process."""
    from cfrl.rl.common import side

    out = {}
    for cores in (2, 1):
        monkeypatch.setattr(side, "local_cores", lambda cores=cores: cores)
        out[cores] = tune_sim(TINY, seed=6, root=tmp_path / str(cores)).path
    for name in sorted(FILES - {"report.json", "report.md"}):
        assert (out[2] / name).read_bytes() == (out[1] / name).read_bytes(), name
    reports = [json.loads((out[c] / "report.json").read_text()) for c in (2, 1)]
    for rep in reports:
        rep.pop("wall_s"), rep.pop("train_wall_s")
    assert reports[0] == reports[1]
    assert reports[0]["gains"]["random"] != reports[0]["gains"]["default"]


def test_the_random_initial_set_is_heard_while_training_and_is_the_result_s():
    from cfrl.rl.tune.train import train

    heard = []
    res = train(TINY, seed=7, on_random=heard.append)
    assert heard == [res.random_initial]
