"""``cfrl gains trim --model NAME``: a gain set whose feed-forward comes from a calibrated model.

The firmware's gains (or another base set) with ``ctrlMel.mass`` and ``ctrlMel.massThrust``
from :func:`cfrl.sim.trim.feed_forward`, written as the next ``policies/gains/vN`` with the
feed-forward in the manifest (the PID's ``posCtlPid.thrustBase`` too, which ``cfrl params
push`` writes beside the ``ctrlMel`` group).  Before it is written, the base set and the
trimmed one fly the report's helix on the model with its effects: the version's report says
what the trim bought.
"""

from __future__ import annotations

import datetime as _dt
import json
import tempfile
from pathlib import Path
from typing import Any

from cfrl.analysis.metrics import tracking
from cfrl.control.trajectories import Helix
from cfrl.rl.common import registry
from cfrl.services.outputs import check_folder
from cfrl.services.tune import SETTLE_S, _cfclient_file, _clean, _versions
from cfrl.sim.closed_loop import fly_named
from cfrl.sim.models import load_named
from cfrl.sim.trim import feed_forward

HELIX = Helix(radius=0.3, height=0.5, duration=10.0)
"""The report's helix, as ``cfrl tune --sim`` judges a set."""


def trim_gains(model: str, base: str = "firmware", root: Path | None = None) -> dict[str, Any]:
    """Write ``base`` with ``model``'s feed-forward as the next gain version; the ``--json``
    summary (the feed-forward, the helix RMSE of both sets on the model, the version)."""
    named = load_named(model)
    check_folder((root or registry.policies_root()) / "gains", "policies folder")
    base_id, base_gains, _ = registry.resolve_gains(base, root)
    ff = feed_forward(named)
    trimmed = ff.apply(base_gains)
    flights = {label: fly_named(HELIX, g, named, settle_s=SETTLE_S)
               for label, g in (("base", base_gains), ("trimmed", trimmed))}
    helix: dict[str, Any] = {}
    for label, tr in flights.items():
        m = tracking(tr.pos, tr.ref)
        helix[label] = {"rmse_m": m.rmse_m, "rmse_3d_m": m.rmse_3d_m, "max_error_m": m.max_error_m}
    report = {"model": model, "base": base_id, "feed_forward": ff.to_dict(),
              "helix": {"test": {"radius": HELIX.radius, "height": HELIX.height,
                                 "duration": HELIX.duration, "settle_s": SETTLE_S},
                        **helix}}
    from cfrl.analysis.plots import plot_tracking

    with tempfile.TemporaryDirectory(prefix="cfrl-trim-") as tmp:
        png = plot_tracking({f"{base_id}": flights["base"], f"{base_id} + trim": flights["trimmed"]},
                            Path(tmp) / "helix.png", title=f"helix on {model} (its effects)")
        files: dict[str, bytes | Path] = {
            registry.GAINS_FILE: (json.dumps(trimmed.to_params(), indent=2) + "\n").encode(),
            "cfclient.yaml": _cfclient_file(trimmed, Path(tmp) / "cfclient.yaml"),
            "report.json": (json.dumps(_clean(report), indent=2) + "\n").encode(),
            "helix.png": png,
        }
        manifest = {
            "config_name": "trim", "defaults": base_id, "defaults_params": base_gains.to_params(),
            "gains_sha256": trimmed.sha256(), "model": model, "feed_forward": ff.to_dict(),
            "created_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "software": _versions(), "helix": _clean(helix),
            "reproduce": f"cfrl gains trim --model {model} --gains {base}",
        }
        v = registry.write_version("gains", files, _clean(manifest), root=root)
    return {"command": "gains trim", "version": v.name, "id": v.id, "path": str(v.path),
            "model": model, "base": base_id, "feed_forward": ff.to_dict(),
            "gains": trimmed.to_dict(), "gains_sha256": trimmed.sha256(), "helix": _clean(helix)}
