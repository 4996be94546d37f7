"""The C value types of the firmware's log and parameter tables, and how values convert.

The firmware stores a variable in one C type and may send it as another (a log block can fetch
a float as FP16); conversions follow C: float to integer truncates toward zero (saturating
here, where C leaves overflow undefined), integer to narrower integer wraps, float32 and FP16
round to nearest.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass


@dataclass(frozen=True)
class CType:
    """One C type: its name, ``struct`` format (little endian), size in bytes, and range."""

    name: str
    fmt: str
    size: int
    is_float: bool
    lo: int = 0
    hi: int = 0

    def convert(self, value: float | int) -> float | int:
        """``value`` as this type would hold it (float32/FP16 rounding, C integer rules)."""
        if self.is_float:
            v = float(value)
            if self.fmt == "<e" and math.isfinite(v) and abs(v) > 65504.0:
                v = math.copysign(math.inf, v)  # FP16 overflows to infinity
            return struct.unpack(self.fmt, struct.pack(self.fmt, v))[0]
        if isinstance(value, float):
            if not math.isfinite(value):
                return 0 if math.isnan(value) else (self.hi if value > 0 else self.lo)
            return max(self.lo, min(self.hi, math.trunc(value)))
        span = self.hi - self.lo + 1
        return (int(value) - self.lo) % span + self.lo

    def pack(self, value: float | int) -> bytes:
        """The little-endian bytes of ``value`` converted to this type."""
        return struct.pack(self.fmt, self.convert(value))

    def unpack(self, data: bytes) -> float | int:
        """The value in the first :attr:`size` bytes of ``data`` (ValueError if too short)."""
        if len(data) < self.size:
            raise ValueError(f"{self.name} needs {self.size} bytes, got {len(data)}")
        return struct.unpack(self.fmt, data[: self.size])[0]


def _int(name: str, fmt: str, size: int, signed: bool) -> CType:
    bits = 8 * size
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    return CType(name, fmt, size, False, lo, hi)


UINT8 = _int("uint8_t", "<B", 1, False)
UINT16 = _int("uint16_t", "<H", 2, False)
UINT32 = _int("uint32_t", "<I", 4, False)
INT8 = _int("int8_t", "<b", 1, True)
INT16 = _int("int16_t", "<h", 2, True)
INT32 = _int("int32_t", "<i", 4, True)
FLOAT = CType("float", "<f", 4, True)
FP16 = CType("FP16", "<e", 2, True)

BY_SHORT_NAME: dict[str, CType] = {
    "u8": UINT8, "u16": UINT16, "u32": UINT32, "i8": INT8, "i16": INT16, "i32": INT32,
    "float": FLOAT, "fp16": FP16,
}
"""Short names used in :mod:`cfrl.firmware.catalog`."""

LOG_TYPE_CODES: dict[int, CType] = {
    1: UINT8, 2: UINT16, 3: UINT32, 4: INT8, 5: INT16, 6: INT32, 7: FLOAT, 8: FP16,
}
"""Type codes of the log TOC and of log-block fetch types."""
LOG_CODE_OF = {t.name: code for code, t in LOG_TYPE_CODES.items()}

PARAM_TYPE_CODES: dict[int, CType] = {
    0x08: UINT8, 0x09: UINT16, 0x0A: UINT32, 0x00: INT8, 0x01: INT16, 0x02: INT32, 0x06: FLOAT,
}
"""Type codes (low nibble) of the parameter TOC."""
PARAM_CODE_OF = {t.name: code for code, t in PARAM_TYPE_CODES.items()}

PARAM_EXTENDED = 0x10
"""Parameter TOC flag: extended type information (here: persistent) is available."""
PARAM_CORE = 0x20
"""Parameter TOC flag: part of the stable core API."""
PARAM_RONLY = 0x40
"""Parameter TOC flag: read-only."""
