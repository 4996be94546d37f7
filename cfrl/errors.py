"""The exception tree.  The CLI catches :class:`CfrlError` once and prints one line.

Each subclass carries an ``exit_code`` so a script can tell failures apart.
"""

from __future__ import annotations


class CfrlError(Exception):
    """Base of every error cfrl raises on purpose."""

    exit_code: int = 1


class ConfigError(CfrlError):
    """Bad input: a value out of range, an unknown name, a malformed file."""

    exit_code = 2


class GainError(ConfigError):
    """A gain set that must not be flown (unknown name, NaN, out of bounds)."""


class ArtifactError(CfrlError):
    """A gain set or policy on disk is missing, incomplete or fails its sha256 check."""

    exit_code = 2


class LogFileError(CfrlError):
    """A flight log that is not MCAP or holds no flight."""

    exit_code = 2


class LogWriteError(LogFileError):
    """Writing a flight log failed part-way (disk full, device gone).

    ``failure`` is a :class:`cfrl.telemetry.log_writer.LogWriteFailure`: what the OS said and how
    much of the log is on disk and readable.  The flight itself was not stopped by it.
    """

    def __init__(self, message: str, failure: object = None) -> None:
        super().__init__(message)
        self.failure = failure


class LogTruncatedError(CfrlError):
    """A flight log that is truncated or corrupt but partly readable."""

    exit_code = 3


class LinkError(CfrlError):
    """The drone could not be reached, or the link was lost."""

    exit_code = 4


class PreflightError(CfrlError):
    """A preflight check refused to fly (battery, deck, estimator, controller)."""

    exit_code = 5


class SafetyAbort(CfrlError):
    """A flight was ended by a safety rule (geofence, tilt, operator interrupt)."""

    exit_code = 6


class FlightError(CfrlError):
    """A flight failed for another reason (timeout, verification)."""

    exit_code = 7


class NotReproduced(CfrlError):
    """A version remade from its recipe whose evaluation is outside the tolerance of the stored
    one (``cfrl policies reproduce``); ``summary`` holds the comparison when set."""

    exit_code = 8
    summary: dict | None = None


class NotConverged(CfrlError):
    """A training that ran to its end and wrote its version, whose final evaluation missed
    the convergence bar: a script chaining training to a flight stops here."""

    exit_code = 9


class OutputError(ConfigError):
    """An output path (``--out``, ``--plot``, ``--log``) that cannot be written: a folder, a
    device, a read-only place, a full disk.  Checked before any flight or training starts."""
