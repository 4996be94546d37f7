"""Reading the small text files a user hands cfrl (gain sets, cfclient parameter files, the
config file, model files, the simulated EEPROM) so that any content is one line of error.

Python's parsers raise more than their own error class on hostile input: ``RecursionError``
for a document nested thousands deep, ``ValueError`` for an integer of more than 4 300
digits (``sys.get_int_max_str_digits``), ``UnicodeDecodeError`` for binary bytes; and JSON
and YAML take a repeated key silently (the last one wins).  Each function here turns all of
it into the caller's :class:`~cfrl.errors.ConfigError` subclass with the file named, and
refuses repeated keys by name.  Reads are bounded (``max_bytes``), so a device that never
ends (``/dev/zero``) or a huge file costs nothing.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

from cfrl.errors import ConfigError

MAX_TEXT_BYTES = 4 * 1024 * 1024
"""The largest configuration file read (4 MiB; the shipped ones are a few KiB)."""


def read_text(path: Path, what: str, error: type[ConfigError] = ConfigError,
              max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of the regular file ``path``, at most ``max_bytes`` bytes long;
    ``error`` naming the file (and ``what`` it should be) otherwise."""
    try:
        mode = os.stat(path).st_mode
        if stat.S_ISDIR(mode):
            raise error(f"{path} is a folder, not {what}")
        if not stat.S_ISREG(mode):  # checked before opening: a FIFO's open() waits for a writer
            raise error(f"{path} is not a regular file (a device or a pipe), not {what}")
        with open(path, "rb") as fh:
            raw = fh.read(max_bytes + 1)
    except FileNotFoundError as exc:
        raise error(f"{path} does not exist") from exc
    except OSError as exc:
        raise error(f"{path}: cannot be read ({exc.strerror or exc})") from exc
    if len(raw) > max_bytes:
        raise error(f"{path}: larger than {max_bytes:,} bytes; not {what}")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file (byte {exc.start} is not UTF-8); "
                    f"expected {what}") from exc


class _Repeated(Exception):
    def __init__(self, key: object) -> None:
        super().__init__(key)
        self.key = key


def _no_repeats(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _Repeated(k)
        out[k] = v
    return out


def _too_long(exc: ValueError) -> str | None:
    """The reason for a ValueError that is Python's integer-length limit, else None."""
    if "integer string conversion" in str(exc) or "Exceeds the limit" in str(exc):
        return "an integer with too many digits"
    return None


def loads_json(text: str, where: object, error: type[ConfigError] = ConfigError) -> Any:
    """``json.loads`` with repeated keys refused; every failure ``error`` with ``where``."""
    try:
        return json.loads(text, object_pairs_hook=_no_repeats)
    except _Repeated as exc:
        raise error(f"{where}: the key {exc.key!r} appears twice in one object") from None
    except json.JSONDecodeError as exc:
        raise error(f"{where}: not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    except RecursionError:
        raise error(f"{where}: not valid JSON (nested too deep)") from None
    except ValueError as exc:
        reason = _too_long(exc) or str(exc).splitlines()[0]
        raise error(f"{where}: not valid JSON ({reason})") from exc


MAX_FLOW_DEPTH = 1000
"""The deepest ``[``/``{`` nesting :func:`loads_yaml` hands to PyYAML.  PyYAML fails deeper
than about 490 levels anyway (a RecursionError), but only after seconds: its scanner rechecks
every open level at each token.  Counted over the whole text (brackets in quoted scalars too),
so the bound sits well above what it can parse."""


def _flow_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` in ``text``, counting every bracket."""
    import numpy as np

    raw = np.frombuffer(text.encode("utf-8", errors="replace"), dtype=np.uint8)
    steps = np.isin(raw, (ord("["), ord("{"))).astype(np.int32) - np.isin(raw, (ord("]"), ord("}")))
    return int(np.cumsum(steps).max(initial=0))


def loads_yaml(text: str, where: object, error: type[ConfigError] = ConfigError) -> Any:
    """``yaml.safe_load`` with repeated mapping keys refused; every failure ``error``."""
    import yaml

    if _flow_depth(text) > MAX_FLOW_DEPTH:  # refused in milliseconds, not after seconds of parsing
        raise error(f"{where}: not valid YAML (nested too deep)")

    class _Loader(yaml.SafeLoader):
        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            if isinstance(node, yaml.MappingNode):
                seen: set[Any] = set()
                for key_node, _ in node.value:
                    if key_node.tag == "tag:yaml.org,2002:merge":
                        continue
                    key = self.construct_object(key_node, deep=True)
                    try:
                        repeated = key in seen
                    except TypeError:
                        continue  # an unhashable key: the constructor says so itself
                    if repeated:
                        raise _Repeated(key)
                    seen.add(key)
            return super().construct_mapping(node, deep=deep)

    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except _Repeated as exc:
        raise error(f"{where}: the key {exc.key!r} appears twice in one mapping") from None
    except yaml.YAMLError as exc:
        raise error(f"{where}: not valid YAML ({exc.__class__.__name__})") from exc
    except RecursionError:
        raise error(f"{where}: not valid YAML (nested too deep)") from None
    except (ValueError, TypeError, OverflowError) as exc:
        reason = (_too_long(exc) if isinstance(exc, ValueError) else None) or \
            f"{exc.__class__.__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        raise error(f"{where}: not valid YAML ({reason})") from exc


def loads_toml(text: str, where: object, error: type[ConfigError] = ConfigError) -> Any:
    """``tomllib.loads``; every failure ``error`` with ``where``."""
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where}: not valid TOML ({exc})") from exc
    except RecursionError:
        raise error(f"{where}: not valid TOML (nested too deep)") from None
    except ValueError as exc:
        reason = _too_long(exc) or str(exc).splitlines()[0]
        raise error(f"{where}: not valid TOML ({reason})") from exc
