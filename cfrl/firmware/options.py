"""Options of a simulated Crazyflie, from a ``sim://`` URI query or ``cfrl sim serve`` flags.

``sim://?deck=flow&loss=0.05&latency_ms=20&drop_after_s=10&vbat=3.9&seed=1&backend=numpy
&eeprom=/tmp/e.json&wind=0.01,0,0``:

- ``deck`` ``flow`` (default: ``deck.bcFlow2`` = 1), ``lighthouse`` (``deck.bcLighthouse4``
  = 1) or ``none``;
- ``loss`` fraction of streamed packets lost in each direction (0–0.9), ``latency_ms`` one-way
  delay added to every packet, ``drop_after_s`` the link goes silent that long after it
  opened (see :mod:`cfrl.link.faults` for exactly what each fault touches);
- ``vbat`` initial battery voltage, V (3.3–4.2; default: a calibrated model's identified rest
  voltage, else 4.1);
- ``seed`` of every noise source (default 0: runs repeat);
- ``backend`` physics, ``pybullet`` (default: the reference, and for one drone the cheaper in
  real time) or ``numpy``;
- ``eeprom`` file of persistent parameters (default ``$CFRL_SIM_EEPROM`` or
  ``.cfrl/sim_eeprom.json`` in the working directory);
- ``wind`` constant world-frame force ``fx,fy,fz`` on the drone, N;
- ``model`` the airframe: ``cf2x`` (default) or a calibrated model under ``policies/models``
  (``cfrl sim calibrate``), flown with the aero effects it was fitted with;
- ``start`` ``x,y`` where the drone stands on the floor at power-on, m in the world frame
  (default ``0,0``).  What it believes follows its deck, as on a real drone: the Lighthouse
  deck measures world positions, so the estimate starts at ``x,y``; the Flow deck (and no
  deck) is relative, so the estimate starts at 0,0 wherever the drone stands;
- ``app`` an onboard app folder (``cfrl policies export VERSION --onboard DIR``): built with
  the host's C compiler and run as the firmware's out-of-tree controller
  (``stabilizer.controller`` 6; :mod:`cfrl.firmware.oot`), its parameters and log group in
  the TOCs;
- ``world`` the name of a shared world the drone joins (:mod:`cfrl.sim.world`): the drones of
  one process with the same name are one fleet, watched for their closest approach;
- ``estimator`` what serves ``stabilizer.estimator`` 2 (the firmware's choice with a
  positioning deck): ``kalman`` (the port of the firmware's Kalman filter,
  :mod:`cfrl.firmware.kalman_estimator`) or ``noise`` (default: the fast noise model on the
  truth, :mod:`cfrl.firmware.estimator`);
- ``lh_rate`` the Lighthouse deck's position rate for the Kalman filter, Hz (default 50;
  1–500), ``lh_delay_ms`` its delay (default 10; 0–500).

cflib's radio options that tools append (``safelink``, ``autoping``, ``ackfilter``) are
accepted and ignored; any other name, or an option given twice, is an error.  ``seed`` is 0 to
2³²-1.  :func:`parse_uri` also reads the files the options name (:meth:`SimOptions.check_files`),
so a file the drone could not use is bad input before any link driver loads.
"""

from __future__ import annotations

import math
import re
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from urllib.parse import parse_qsl, urlsplit

from cfrl.errors import ConfigError

SCHEME = "sim"
DECKS = ("flow", "lighthouse", "none")
BACKENDS = ("numpy", "pybullet")
ESTIMATORS = ("kalman", "noise")
_IGNORED = {"safelink", "autoping", "ackfilter"}
START_MAX_M = 1000.0
"""The farthest start from the world origin, m (a lab, not a map: far out, float32 logs
lose millimetres)."""
_WORLD_NAME = re.compile(r"[A-Za-z0-9_.:-]{1,64}")


@dataclass(frozen=True)
class SimOptions:
    """Everything that configures one simulated drone and its link (SI units)."""

    deck: str = "flow"
    loss: float = 0.0
    latency_ms: float = 0.0
    drop_after_s: float | None = None
    vbat: float | None = None
    """Initial battery voltage, V; None: an identified battery's own rest voltage, else 4.1."""
    seed: int = 0
    backend: str = "pybullet"
    eeprom: Path | None = None
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    model: str = "cf2x"
    estimate_error: Path | None = None
    """A recorded estimate error the controller sees (:mod:`cfrl.firmware.estimate_track`)."""
    start: tuple[float, float] = (0.0, 0.0)
    """Where the body stands on the floor at power-on, x, y m (world frame)."""
    world: str | None = None
    """The shared world the drone joins by name (:mod:`cfrl.sim.world`); None: alone."""
    app: Path | None = None
    """An onboard app folder (``cfrl policies export VERSION --onboard DIR``) the drone runs as
    its out-of-tree controller (:mod:`cfrl.firmware.oot`); None: a build without one."""
    estimator: str = "noise"
    """What serves ``stabilizer.estimator`` 2: ``kalman`` or ``noise`` (see the module)."""
    lh_rate: float = 50.0
    """Lighthouse positions into the Kalman filter, Hz."""
    lh_delay_ms: float = 10.0
    """Their delay from the measured instant, ms."""
    physics_dt: float | None = None
    """Physics step, s: 0.001 (one per 1 kHz firmware tick) or 0.002 (two ticks per step);
    None picks by cost: 1 ms for pybullet, 2 ms for numpy (whose 1 ms step costs a quarter of
    a core in real time, see ``bench/link_loop.py --tick-cost``)."""

    @property
    def physics_step(self) -> float:
        """The physics step in use, s."""
        if self.physics_dt is not None:
            return self.physics_dt
        return 0.001 if self.backend == "pybullet" else 0.002

    def __post_init__(self) -> None:
        """Check every value on construction (ConfigError with the offending option)."""
        if self.deck not in DECKS:
            raise ConfigError(f"deck={self.deck!r}: choose one of {', '.join(DECKS)}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"backend={self.backend!r}: choose one of {', '.join(BACKENDS)}")
        if not 0.0 <= self.loss <= 0.9:
            raise ConfigError(f"loss={self.loss:g}: must be a fraction between 0 and 0.9")
        if not 0.0 <= self.latency_ms <= 2000.0:
            raise ConfigError(f"latency_ms={self.latency_ms:g}: must be between 0 and 2000")
        if self.drop_after_s is not None and not (math.isfinite(self.drop_after_s)
                                                  and 0.0 < self.drop_after_s <= threading.TIMEOUT_MAX):
            # inf or 1e300 s is no drop at all: leaving the option out says that
            raise ConfigError(f"drop_after_s={self.drop_after_s:g}: must be a positive number of seconds, "
                              f"at most {threading.TIMEOUT_MAX:.3g}")
        if self.vbat is not None and not 3.3 <= self.vbat <= 4.2:
            raise ConfigError(f"vbat={self.vbat:g}: a LiPo cell is between 3.3 and 4.2 V")
        if not all(math.isfinite(f) and abs(f) <= 1.0 for f in self.wind):
            raise ConfigError(f"wind={self.wind}: each component must be within ±1 N")
        if isinstance(self.seed, bool) or not 0 <= self.seed < 2**32:
            raise ConfigError(f"seed={self.seed}: must be an integer from 0 to {2**32 - 1}")
        from cfrl.sim.models import check_name

        check_name(self.model)
        if self.estimate_error is not None and not Path(self.estimate_error).is_file():
            raise ConfigError(f"estimate_error={self.estimate_error}: no such file")
        if not (len(self.start) == 2 and all(math.isfinite(v) and abs(v) <= START_MAX_M
                                                 for v in self.start)):
            raise ConfigError(f"start={self.start}: give x,y within ±{START_MAX_M:g} m")
        if self.world is not None and not _WORLD_NAME.fullmatch(self.world):
            raise ConfigError(f"world={self.world!r}: a name of letters, digits, '-', '_', '.' "
                              "or ':' (at most 64)")
        if self.estimator not in ESTIMATORS:
            raise ConfigError(f"estimator={self.estimator!r}: choose one of {', '.join(ESTIMATORS)}")
        if not 1.0 <= self.lh_rate <= 500.0:
            raise ConfigError(f"lh_rate={self.lh_rate:g}: must be between 1 and 500 Hz")
        if not 0.0 <= self.lh_delay_ms <= 500.0:
            raise ConfigError(f"lh_delay_ms={self.lh_delay_ms:g}: must be between 0 and 500 ms")
        if self.physics_dt not in (None, 0.001, 0.002):
            raise ConfigError(f"physics_dt={self.physics_dt:g}: 0.001 or 0.002 s")

    def check_files(self) -> None:
        """Read what the options name, as the drone will at power-on: the EEPROM file (and
        that it can be written), the model and the estimate-error track.  ConfigError (or
        ArtifactError for a damaged model file, both exit 2) here, before a link driver
        loads, where the driver would turn them into a failed connection."""
        from cfrl.firmware.eeprom import Eeprom
        from cfrl.firmware.estimate_track import load_track
        from cfrl.sim.models import load_named

        if self.eeprom is not None:
            Eeprom(self.eeprom).check()
        load_named(self.model)
        if self.estimate_error is not None:
            load_track(Path(self.estimate_error))
        if self.app is not None:
            from cfrl.firmware.oot import built_library

            built_library(Path(self.app))  # no compiler, or C that does not build: one line

    def with_changes(self, **changes: object) -> SimOptions:
        """A validated copy with some options changed."""
        return replace(self, **changes)  # type: ignore[arg-type]


def _number(key: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"sim:// option {key}={text!r} is not a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"sim:// option {key}={text!r} is not finite")
    return value


def parse_uri(uri: str, check_files: bool = True) -> SimOptions:
    """Options from a ``sim://`` URI (ConfigError for another scheme, a bad or repeated option,
    or, with ``check_files``, a file it names that the drone could not use: see
    :meth:`SimOptions.check_files`)."""
    try:
        parts = urlsplit(uri)
    except ValueError as exc:
        raise ConfigError(f"{uri!r} is not a well-formed URI ({exc})") from None
    if parts.scheme != SCHEME:
        raise ConfigError(f"{uri!r} is not a sim:// URI")
    fields: dict[str, object] = {}
    seen: set[str] = set()
    for key, text in parse_qsl(parts.query, keep_blank_values=True):
        if key in _IGNORED:
            continue
        if key in seen:
            raise ConfigError(f"sim:// option {key} is given twice; give it once")
        seen.add(key)
        if key in ("deck", "backend", "model", "estimator"):
            fields[key] = text
        elif key in ("loss", "latency_ms", "vbat", "drop_after_s", "lh_rate", "lh_delay_ms"):
            fields[key] = _number(key, text)
        elif key == "seed":
            try:
                fields["seed"] = int(text)
            except ValueError:
                raise ConfigError(f"sim:// option seed={text!r} is not an integer") from None
        elif key == "app":
            if not text:
                raise ConfigError("sim:// option app= needs an app folder")
            fields["app"] = Path(text)
        elif key == "estimate_error":
            if not text:
                raise ConfigError("sim:// option estimate_error= needs a file path")
            fields["estimate_error"] = Path(text)
        elif key == "eeprom":
            if not text:
                raise ConfigError("sim:// option eeprom= needs a file path")
            fields["eeprom"] = Path(text)
        elif key == "start":
            comps = text.split(",")
            if len(comps) != 2:
                raise ConfigError(f"sim:// option start={text!r}: give x,y in metres")
            fields["start"] = tuple(_number("start", c) for c in comps)
        elif key == "world":
            fields["world"] = text
        elif key == "wind":
            comps = text.split(",")
            if len(comps) != 3:
                raise ConfigError(f"sim:// option wind={text!r}: give fx,fy,fz in newtons")
            fields["wind"] = tuple(_number("wind", c) for c in comps)
        else:
            raise ConfigError(
                f"unknown sim:// option {key!r}; known: deck, loss, latency_ms, drop_after_s, "
                "vbat, seed, backend, eeprom, wind, model, estimate_error, start, world, app, "
                "estimator, lh_rate, lh_delay_ms")
    opts = SimOptions(**fields)  # type: ignore[arg-type]
    if check_files:
        opts.check_files()
    return opts
