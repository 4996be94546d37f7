"""Closed-loop hover training with its evaluations and figures beside the learner
(:mod:`cfrl.rl.common.side`): the version is the one made with everything in the job's process."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cfrl.rl.common import side
from cfrl.services.hover import train_hover_job

SAME_BYTES = ("actor.safetensors", "learning_curve.png", "trajectories.png")


def _curve_without_wall(path: Path) -> list[list[str]]:
    rows = [line.split(",") for line in path.read_text().splitlines()]
    col = rows[0].index("wall_s")
    return [r[:col] + r[col + 1:] for r in rows]


def test_evaluations_beside_the_learner_make_the_same_version(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    made = {}
    # 6144 timesteps: the periodic evaluations at 2048 and 4096 (each split between the two
    # processes), the last at 6144, then the final evaluation and the figures
    over = {"first_eval": 2048, "eval_every": 2048, "learning_starts": 1024, "gradient_steps": 2,
            "patience": 99}
    for cores in (2, 1):
        monkeypatch.setattr(side, "local_cores", lambda cores=cores: cores)
        s = train_hover_job(approach="closed-loop", config="fast", timesteps=6144, seed=1,
                            root=tmp_path / str(cores), overrides=over)
        made[cores] = Path(s["path"])
    a, b = made[2], made[1]
    for name in SAME_BYTES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    curve = _curve_without_wall(a / "learning_curve.csv")
    assert curve == _curve_without_wall(b / "learning_curve.csv")
    assert sum(1 for r in curve[1:] if r[-1] not in ("", "nan")) == 3  # three evaluations
    ma, mb = (json.loads((p / "manifest.json").read_text()) for p in (a, b))
    assert ma["evaluation"] == mb["evaluation"] and ma["evaluation"]["heldout"]["heldout"]
    assert ma["timesteps"] == mb["timesteps"] == 6144
