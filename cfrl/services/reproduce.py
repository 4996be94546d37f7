"""``cfrl policies reproduce``: remake a stored version from its recipe and compare.

The recipe is the manifest's ``reproduce`` line (every hover policy and trimmed gain set has
one); a tuned gain set written before tune recorded one gets it rebuilt from its manifest's
fields (config, seed, flights, model, randomize, trim), and a hover line that omits the gain set
gets the one the manifest recorded, so the remake flies what the original flew.  The recipe runs
as a new user would run it: the ``cfrl`` CLI in a fresh process, on a scratch policies folder
holding a copy of the calibrated models and gain sets (never the real ``policies/``, which the
remake leaves untouched).

The comparison:

- **identical**: the primary artifact (``gains.json`` for a gain set, ``actor.safetensors`` for a
  policy) has the same bytes;
- **within tolerance**: the bytes differ (the first difference is named: the gain, or the
  tensor and its largest difference), but every quality figure of the two evaluations (final
  distances and, for gain sets, helix RMSE, m; unstable fractions) is within the tolerance;
- **different**: a quality figure is outside it (:class:`NotReproduced`, exit 8).

Each verdict carries the software differences between the machine that made the version and
this one (:mod:`cfrl.rl.common.provenance`): the likeliest cause of a byte difference.

The recipe runs with the maths dispatch its maker recorded (:func:`cfrl.maths_pin.as_made`), not
this process's: the pins of :mod:`cfrl.maths_pin` move some of MKL's products even on an AVX2
machine, so a version made before them remakes its bytes only unpinned.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cfrl import maths_pin
from cfrl.errors import ArtifactError, CfrlError, ConfigError, NotConverged, NotReproduced
from cfrl.rl.common import provenance, registry
from cfrl.services.outputs import check_folder

PRIMARY = {"gains": registry.GAINS_FILE, "hover": "actor.safetensors"}
FRACTION_TOLERANCE = 0.02
"""How far an unstable fraction may move (absolute) and still count as the same quality."""


@dataclass(frozen=True)
class Recipe:
    """The CLI arguments (after ``cfrl``) that remake a version, and how they were found."""

    args: list[str]
    source: str
    """``manifest`` (its own line), ``manifest+gains`` (its line, with the gain set it recorded)
    or ``fields`` (rebuilt from a tune manifest's fields)."""

    @property
    def line(self) -> str:
        return shlex.join(["cfrl", *self.args])

    @property
    def wall_cap_s(self) -> float | None:
        """The ``--max-wall-s`` the recipe stops at, s (None without one): where such a training
        stops depends on how fast the host is, so it remakes its bytes only on a host as fast."""
        for i, word in enumerate(self.args):
            value = word.partition("=")[2] if word.startswith("--max-wall-s=") else (
                self.args[i + 1] if word == "--max-wall-s" and i + 1 < len(self.args) else None)
            if value is not None:
                try:
                    return float(value)
                except ValueError:
                    return None
        return None


def recipe(kind: str, manifest: dict[str, Any]) -> Recipe:
    """The recipe of a stored version (ArtifactError when the manifest does not say enough)."""
    line = manifest.get("reproduce")
    if manifest.get("reproduce_overrides"):
        raise ArtifactError(f"the {kind} version was trained with settings no CLI flag gives "
                            f"({', '.join(sorted(manifest['reproduce_overrides']))}): its reproduce "
                            "line is not its recipe")
    if line:
        args = shlex.split(line)
        if not args or args[0] != "cfrl":
            raise ArtifactError(f"the manifest's reproduce line {line!r} is not a cfrl command")
        args = args[1:]
        gains = (manifest.get("gains") or {}).get("id") if kind == "hover" else None
        if gains and "--gains" not in args:
            return Recipe([*args, "--gains", str(gains).removeprefix("gains/")], "manifest+gains")
        return Recipe(args, "manifest")
    if kind == "gains" and manifest.get("config_name"):
        args = ["tune", "--sim", "--config", str(manifest["config_name"]),
                "--seed", str(manifest.get("seed", 0))]
        if manifest.get("timesteps") is not None:
            args += ["--timesteps", str(manifest["timesteps"])]
        model = manifest.get("model") or "cf2x"
        args += ["--model", str(model)]
        if manifest.get("randomize"):
            args.append("--randomize")
        args.append("--trim" if manifest.get("feed_forward") else "--no-trim")
        return Recipe(args, "fields")
    raise ArtifactError(f"the {kind} manifest records no recipe (no reproduce line)")


def _scratch_root(kind: str, source: Path) -> Path:
    """A scratch policies folder: the models and, for a policy, the gain sets (with their pins),
    so the recipe resolves what the original resolved; the version's own kind starts empty."""
    root = Path(tempfile.mkdtemp(prefix="cfrl-reproduce-"))
    copied = ["models"] + (["gains"] if kind == "hover" else [])
    for name in copied:
        if (source / name).is_dir():
            shutil.copytree(source / name, root / name)
    pins_file = source / "pins.json"
    if pins_file.is_file():
        pins = json.loads(pins_file.read_text(encoding="utf-8"))
        pins["pins"] = {k: v for k, v in pins.get("pins", {}).items() if k.split("/")[0] in copied}
        (root / "pins.json").write_text(json.dumps(pins, indent=2) + "\n", encoding="utf-8")
    (root / kind).mkdir(exist_ok=True)
    return root


def run_recipe(r: Recipe, root: Path, timeout_s: float | None = None,
               dispatch: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the recipe's CLI in a fresh process on the policies folder ``root``, with the maths
    dispatch ``dispatch`` (the maker's recorded ``maths_dispatch``; None: made before the pins,
    so unpinned); its ``--json`` summary (the training's progress goes to this process's stderr
    as it would for a user)."""
    env = dict(maths_pin.as_made(dispatch, dict(os.environ)), CFRL_POLICIES=str(root))
    cmd = [sys.executable, "-m", "cfrl.cli.main", *r.args, "--json"]
    try:
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise CfrlError(f"the recipe ran past {timeout_s:g} s: {r.line}") from None
    out = proc.stdout
    # a recipe whose training did not converge still wrote its version: that is what is compared
    if proc.returncode not in (0, NotConverged.exit_code) or "{" not in out:
        raise CfrlError(f"the recipe failed (exit {proc.returncode}): {r.line}")
    return json.loads(out[out.index("{"):])


def first_difference(kind: str, old: Path, new: Path) -> str | None:
    """What differs first between two versions' primary artifacts (None when the bytes agree)."""
    name = PRIMARY[kind]
    a, b = (old / name).read_bytes(), (new / name).read_bytes()
    if a == b:
        return None
    if kind == "gains":
        ga, gb = json.loads(a), json.loads(b)
        for key in sorted(set(ga) | set(gb)):
            x, y = ga.get(key), gb.get(key)
            if x != y:
                if isinstance(x, int | float) and isinstance(y, int | float) and x:
                    return f"{key}: {x:.6g} stored, {y:.6g} remade ({100.0 * (y - x) / abs(x):+.3g} %)"
                return f"{key}: {x!r} stored, {y!r} remade"
        return "the same gains written in other bytes"
    import numpy as np
    from safetensors.numpy import load

    ta, tb = load(a), load(b)
    for key in sorted(set(ta) | set(tb)):
        if key not in ta or key not in tb:
            return f"tensor {key} only in the {'remade' if key in tb else 'stored'} actor"
        x, y = ta[key], tb[key]
        if x.shape != y.shape:
            return f"tensor {key}: shape {x.shape} stored, {y.shape} remade"
        if not np.array_equal(x, y):
            return f"tensor {key}: largest difference {float(np.max(np.abs(x - y))):.3g}"
    return "the same tensors written in other bytes"


def quality(kind: str, path: Path, manifest: dict[str, Any]) -> dict[str, float]:
    """The evaluation figures a remake is judged on: metres (``…_m``) and fractions."""
    q: dict[str, float] = {}
    if kind == "hover":
        ev = manifest.get("evaluation") or {}
        for e in ev.get("episodes", []):
            start = ",".join(f"{v:g}" for v in e.get("start", []))
            q[f"final_distance_m[{start}]"] = float(e["final_distance_m"])
        pop = manifest.get("population_evaluation") or {}
        if "unstable_fraction" in pop:
            q["population_unstable_fraction"] = float(pop["unstable_fraction"])
        return q
    report = path / "report.json"
    if report.is_file():
        rep = json.loads(report.read_text(encoding="utf-8"))
        tuned = (rep.get("helix_rmse_3d_m") or {}).get("tuned")
        if tuned is not None:
            q["helix_rmse_3d_m"] = float(tuned)
    helix = manifest.get("helix") or {}
    trimmed = (helix.get("trimmed") or {}).get("rmse_3d_m")
    if trimmed is not None:
        q["helix_rmse_3d_m"] = float(trimmed)
    pop_set = ((manifest.get("population") or {}).get("set")) or {}
    if "median_rmse_3d_m" in pop_set:
        q["population_median_rmse_3d_m"] = float(pop_set["median_rmse_3d_m"])
    if "unstable_fraction" in pop_set:
        q["population_unstable_fraction"] = float(pop_set["unstable_fraction"])
    return q


def judge(stored: dict[str, float], remade: dict[str, float], tolerance_m: float) -> list[dict[str, Any]]:
    """Each quality figure of both, its difference and whether it is within the tolerance."""
    rows = []
    for key in sorted(set(stored) | set(remade)):
        a, b = stored.get(key), remade.get(key)
        tol = FRACTION_TOLERANCE if key.endswith("fraction") else tolerance_m
        ok = a is not None and b is not None and abs(b - a) <= tol
        rows.append({"figure": key, "stored": a, "remade": b, "tolerance": tol, "within": ok})
    return rows


def config_differences(stored: Any, remade: Any, at: str = "") -> list[str]:
    """Each setting of two manifests' ``config`` blocks that differs, as ``path: stored → remade``:
    a recipe whose preset changed since the version was made names what changed."""
    if isinstance(stored, dict) and isinstance(remade, dict):
        out: list[str] = []
        for key in sorted(set(stored) | set(remade), key=str):
            out += config_differences(stored.get(key), remade.get(key), f"{at}.{key}" if at else str(key))
        return out
    return [] if stored == remade else [f"{at}: {stored!r} stored, {remade!r} remade"]


MAX_TOLERANCE_M = 1.0
"""The widest ``--tolerance-m``, m: the distances judged are centimetres (5 mm by default); a
tolerance of metres would call any remake that flies at all reproduced."""


def reproduce(version: str, kind: str = "hover", tolerance_m: float = 0.005, keep: Path | None = None,
              root: Path | None = None, timeout_s: float | None = None,
              on_recipe: Callable[[Recipe], None] | None = None) -> dict[str, Any]:
    """Remake ``version`` from its recipe and compare (see the module notes); the ``--json``
    summary.  ``keep`` copies the remade version folder there; raises :class:`NotReproduced`
    (after the comparison, carrying the summary) when it is different."""
    if kind not in PRIMARY:
        raise ConfigError(f"unknown kind {kind!r}; choose one of {', '.join(PRIMARY)}")
    if not (math.isfinite(tolerance_m) and 0.0 <= tolerance_m <= MAX_TOLERANCE_M):
        # inf, or metres, would pass any remake as within tolerance
        raise ConfigError(f"--tolerance-m must be a finite distance in [0, {MAX_TOLERANCE_M:g}] m, "
                          f"got {tolerance_m!r}")
    if keep is not None and keep.exists():
        raise ConfigError(f"--keep {keep} exists; name a new folder")
    if keep is not None:
        check_folder(keep, "--keep")  # before the remake, which can take many minutes
    source = root or registry.policies_root()
    stored = registry.resolve(kind, version, source)
    r = recipe(kind, stored.manifest)
    if on_recipe is not None:
        on_recipe(r)
    scratch = _scratch_root(kind, source)
    try:
        made_with = (stored.manifest.get("software") or {}).get("maths_dispatch")
        out = run_recipe(r, scratch, timeout_s, made_with)
        new_path = Path(out["path"])
        remade = registry.resolve(kind, new_path.name, scratch)
        diff = first_difference(kind, stored.path, remade.path)
        rows = judge(quality(kind, stored.path, stored.manifest), quality(kind, remade.path, remade.manifest),
                     tolerance_m)
        files = {name: stored.manifest["files"].get(name) == digest
                 for name, digest in remade.manifest.get("files", {}).items()}
        if keep is not None:
            shutil.copytree(remade.path, keep)
        verdict = "identical" if diff is None else "within tolerance" if rows and all(
            x["within"] for x in rows) else "different"
        summary = {
            "command": "policies reproduce", "kind": kind, "version": stored.name, "id": stored.id,
            "recipe": r.line, "recipe_source": r.source, "verdict": verdict,
            "bytes_equal": diff is None, "primary": PRIMARY[kind], "first_difference": diff,
            "files_equal": files, "quality": rows, "tolerance_m": tolerance_m,
            "config_differences": config_differences(stored.manifest.get("config"),
                                                     remade.manifest.get("config")),
            "software_differences": provenance.differences(stored.manifest.get("software") or {},
                                                           remade.manifest.get("software") or {}),
            "maths_dispatch": {k: (made_with or {}).get(k) for k in maths_pin.PINS},
            "wall_cap_s": r.wall_cap_s,
            "remade_wall_s": out.get("wall_time_s", out.get("wall_s")),
            "kept": str(keep) if keep is not None else None,
        }
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    if verdict == "different":
        err = NotReproduced(f"{kind} {stored.name} does not reproduce: {diff}; "
                            + "; ".join(f"{x['figure']} {x['stored']} stored, {x['remade']} remade"
                                        for x in rows if not x["within"]))
        err.summary = summary
        raise err
    return summary
