"""``cfrl hover --onboard``: the URI an onboard flight opens and what the summary adds.

On ``sim://`` the drone runs the app's own C (:mod:`cfrl.firmware.oot`): ``sim://?app=DIR``
flies the app in ``DIR`` (refused when it was exported from another version than the one
flown); a ``sim://`` URI without ``app`` gets the policy's app exported into a temporary
folder (removed after the flight) and added to its query.  Any other URI is flown as it is:
the drone must carry the app (flashed; :func:`cfrl.flight.onboard_loop.check_app` says so
when it does not).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any
from urllib.parse import quote

from cfrl.errors import ConfigError
from cfrl.onboard.policy_c import APPROACHES


def check_onboard(pol: Any) -> None:
    """ConfigError unless ``pol`` is a policy the onboard app can run."""
    if getattr(pol, "approach", None) not in APPROACHES:
        raise ConfigError(f"--onboard flies low-level policies ({', '.join(APPROACHES)}); "
                          f"{pol.name} is a {pol.approach} policy")


def onboard_uri(pol: Any, uri: str) -> tuple[str, Path | None]:
    """(the URI to fly, a temporary app folder to remove afterwards or None)."""
    if not uri.startswith("sim://"):
        return uri, None
    from cfrl.firmware.options import parse_uri

    opts = parse_uri(uri, check_files=False)
    if opts.app is not None:
        src = Path(opts.app) / "src" / "policy.c"
        text = src.read_text(errors="replace") if src.is_file() else ""
        if f'"{pol.version_id}"' not in text:
            raise ConfigError(f"app={opts.app} does not hold hover {pol.name} ({pol.version_id}): export it "
                              f"with cfrl policies export {pol.name} --onboard DIR")
        parse_uri(uri)  # builds it: no compiler, or C that does not build, is one line here
        return uri, None
    from cfrl.onboard.export import export_onboard

    tmp = Path(tempfile.mkdtemp(prefix="cfrl-onboard-"))
    try:
        export_onboard(str(pol.path), tmp / "app")  # the very folder flown (verified again)
        sep = "&" if "?" in uri else "?"
        flown = f"{uri}{sep}app={quote(str(tmp / 'app'))}"
        parse_uri(flown)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return flown, tmp


def window_setpoints(drone: Any, window_ms: tuple[int, int] | None) -> int | None:
    """How many streamed setpoints the drone took between arming the app and the end of the
    watch (its own clock); None where the link cannot say (not ``sim://``)."""
    journal = drone.received_setpoints()
    if journal is None or window_ms is None:
        return None
    lo, hi = window_ms
    return sum(1 for ms, _ in journal if lo <= ms <= hi)
