"""The simulated drone's EEPROM: persistent parameters in a JSON file that outlives the sim.

cflib's ``persistent_store`` / ``persistent_get_state`` / ``persistent_clear`` land here, and
a simulated drone powering on applies every stored value, as the firmware does from its
EEPROM at boot.  The file is ``{"format": "cfrl-sim-eeprom", "version": 1, "params":
{"group.name": value}, "blobs": {"configblock": hex}}`` (``blobs``, optional, holds raw byte
regions of the EEPROM that are not parameters: the radio config block); writes go to a
temporary file that replaces the old one, so a crash never leaves half a file.  The bytes a
client reads through the memory port are built from this file
(:mod:`cfrl.firmware.mem_eeprom`).

Default location: ``$CFRL_SIM_EEPROM`` or ``.cfrl/sim_eeprom.json`` in the working directory.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import threading
from pathlib import Path

from cfrl.errors import ConfigError

ENV_VAR = "CFRL_SIM_EEPROM"
DEFAULT_PATH = Path(".cfrl") / "sim_eeprom.json"
FORMAT = "cfrl-sim-eeprom"

_LOCK = threading.Lock()  # one process may run several simulated drones on one file

MAX_FILE_BYTES = 16 * 0x1FFF
"""The largest EEPROM file read: 16 times the 24AA64's 8 KiB (``mem_eeprom.EEPROM_SIZE``), room
for every parameter it can hold written as JSON and its config block as hex; a larger file (or
a device such as ``/dev/zero``, which never ends) is refused after that many bytes."""


def default_path() -> Path:
    """``$CFRL_SIM_EEPROM`` if set, else ``.cfrl/sim_eeprom.json`` under the current directory."""
    env = os.environ.get(ENV_VAR)
    return Path(env) if env else Path.cwd() / DEFAULT_PATH


class Eeprom:
    """Stored parameter values by ``group.name`` (numbers as the firmware holds them)."""

    def __init__(self, path: Path | str | None = None) -> None:
        self.path = Path(path) if path is not None else default_path()

    def _doc(self) -> dict:
        if not self.path.exists():
            return {"params": {}}
        from cfrl.safeload import loads_json, read_text

        try:
            doc = loads_json(read_text(self.path, f"a {FORMAT} file", max_bytes=MAX_FILE_BYTES),
                             self.path)
        except ConfigError as exc:
            raise ConfigError(f"simulated EEPROM unreadable: {exc}") from exc
        if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(
                doc.get("params"), dict):
            raise ConfigError(f"simulated EEPROM {self.path} is not a {FORMAT} file")
        blobs = doc.get("blobs", {})
        if not isinstance(blobs, dict) or not all(isinstance(v, str) for v in blobs.values()):
            raise ConfigError(f"simulated EEPROM {self.path}: blobs must map names to hex")
        return doc

    def _blobs(self) -> dict[str, str]:
        return dict(self._doc().get("blobs", {}))

    def _read(self) -> dict[str, float | int]:
        doc = self._doc()
        out: dict[str, float | int] = {}
        for name, value in doc["params"].items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"simulated EEPROM {self.path}: {name} is not a number")
            out[str(name)] = value
        return out

    def _write(self, params: dict[str, float | int], blobs: dict[str, str] | None = None) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if blobs is None:
            blobs = self._blobs() if self.path.exists() else {}
        doc: dict = {"format": FORMAT, "version": 1, "params": dict(sorted(params.items()))}
        if blobs:
            doc["blobs"] = dict(sorted(blobs.items()))
        fd, tmp = tempfile.mkstemp(prefix=".eeprom-", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w") as fh:
                json.dump(doc, fh, indent=1, allow_nan=False)
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def check(self) -> None:
        """:class:`ConfigError` unless the file is absent or a readable EEPROM file, and the
        simulation can write it (a temporary file beside it, then a rename): so a bad or
        unwritable ``eeprom=`` is refused before a drone powers on.  Nothing is left behind."""
        p = self.path
        with _LOCK:
            self._read()
        base = p.parent
        while not base.exists() and base != base.parent:
            base = base.parent
        if not base.is_dir():
            raise ConfigError(f"simulated EEPROM {p}: {base} is not a folder")
        try:
            fd, probe = tempfile.mkstemp(prefix=".eeprom-probe-", dir=base)
        except OSError as exc:
            raise ConfigError(f"simulated EEPROM {p} cannot be written: no file can be created "
                              f"in {base} ({exc.strerror or exc})") from exc
        os.close(fd)
        os.unlink(probe)

    def load(self) -> dict[str, float | int]:
        """Every stored value (empty when the file does not exist yet)."""
        with _LOCK:
            return self._read()

    def fetch(self, name: str) -> float | int | None:
        """The stored value of ``name``, or None."""
        return self.load().get(name)

    def store(self, name: str, value: float | int) -> bool:
        """Store one value; False when it cannot be stored (not finite, file not writable)."""
        if isinstance(value, float) and not math.isfinite(value):
            return False
        with _LOCK:
            try:
                params = self._read()
                params[name] = value
                self._write(params)
            except (OSError, ConfigError):
                return False
        return True

    def delete(self, name: str) -> bool:
        """Remove one value; False when it was not stored (as the firmware's storage reports)."""
        with _LOCK:
            try:
                params = self._read()
                if name not in params:
                    return False
                del params[name]
                self._write(params)
            except (OSError, ConfigError):
                return False
        return True

    def load_blob(self, name: str) -> bytes | None:
        """Raw bytes stored under ``name`` (the EEPROM's config block), or None."""
        with _LOCK:
            try:
                text = self._blobs().get(name)
            except ConfigError:
                return None
        if text is None:
            return None
        try:
            return bytes.fromhex(text)
        except ValueError:
            return None

    def store_blob(self, name: str, data: bytes) -> bool:
        """Store raw bytes under ``name``; False when the file cannot be written."""
        with _LOCK:
            try:
                blobs = self._blobs()
                blobs[name] = bytes(data).hex()
                self._write(self._read(), blobs)
            except (OSError, ConfigError):
                return False
        return True

    def replace_params(self, params: dict[str, float | int]) -> bool:
        """Replace every stored parameter at once (a client rewrote the store's bytes)."""
        with _LOCK:
            try:
                self._write(dict(params))
            except (OSError, ConfigError, ValueError):
                return False
        return True
