"""The firmware's failed ``ASSERT``: what ``cfassert.c`` and ``system.c`` do, as data.

crazyflie-firmware 2026.08, ``src/utils/src/cfassert.c`` ``assertFail``: interrupts off, the
file and line stored in the ``.nzds`` RAM section (not cleared by a reset, lost at power-off),
``DEBUG_PRINT("Assert failed %s:%d")``, ``motorsStop()``, ``ledShowFaultPattern()`` (red LEDs
on, green and blue off), then ``NVIC_SystemReset()`` of the STM32 alone (not with a debugger
attached; the nRF51 radio chip keeps running, so the radio link is not dropped).  The console
line goes into the CRTP transmit queue and the reset wipes it before it is sent: no client ever
reads it.

At the next boot ``system.c`` ``systemTask`` runs ``cfAssertNormalStartTest``, which finds the
snapshot, prints ``The system resumed after a failed assert [WARNING]`` and the snapshot
(``printAssertSnapshotData``), clears it and fails the self test: ``system.selftestPassed`` is 0
and ``systemStart()`` is never called, so every task behind ``systemWaitStart()`` (stabilizer,
estimators, power management, sensors) never runs — the drone answers its link (parameters,
logs, console, commanders take packets) but never flies again until it is power cycled
(``selftestPassed`` is read-only in 2026.08, so the old "force start" by writing it is gone).
Writing ``system.assertInfo`` non-zero prints the snapshot again (the idle hook, which sets it
back to 0); ``system.doAssert`` non-zero fails an assert on purpose (``doAssertCallback``).

Everything here is firmware text and locations of 2026.08 (``__FILE__`` as its build spells
it); :class:`cfrl.firmware.firmware.Firmware` acts on it.
"""

from __future__ import annotations

from dataclasses import dataclass

from cfrl.errors import CfrlError

RPYT_FILE = "src/modules/src/crtp_commander_rpyt.c"
RPYT_CAREFREE_LINE = 109
"""``yawModeUpdate``: ``case CAREFREE: ASSERT(false);`` (the carefree rotation was removed)."""
SYSTEM_FILE = "src/modules/src/system.c"
DO_ASSERT_LINE = 438
"""``doAssertCallback``: ``ASSERT_FAILED();`` when ``system.doAssert`` is written non-zero."""

REBOOT_MS = 1000
"""How long the STM32 is silent between the assert and its boot messages, ms.  A modelling
choice of the order of a Crazyflie's boot, not a firmware constant: while it lasts no packet
is answered (the nRF51 acknowledges them on the radio; nothing comes back)."""


class FirmwareAssert(CfrlError):
    """A simulated ``ASSERT`` failed at ``file``:``line`` (raised inside the simulated firmware
    and handled there: the STM32 stops its motors and resets)."""

    def __init__(self, file: str, line: int) -> None:
        super().__init__(f"Assert failed {file}:{line}")
        self.file = file
        self.line = line


@dataclass(frozen=True)
class AssertSnapshot:
    """What ``storeAssertFileData`` keeps across the reset (``SnapshotTypeFile``)."""

    file: str
    line: int


def fail_text(snap: AssertSnapshot) -> str:
    """``assertFail``'s own line (queued, never transmitted: the reset comes first)."""
    return f"SYS: Assert failed {snap.file}:{snap.line}"


def snapshot_text(snap: AssertSnapshot | None) -> str:
    """``printAssertSnapshotData`` for a file snapshot, or for none (a normal start)."""
    if snap is None:
        return "SYS: No assert information found"
    return f"SYS: Assert failed at {snap.file}:{snap.line}"


def boot_lines(device: str, release: str, cpu_id: tuple[int, int, int], flash_kb: int,
               snap: AssertSnapshot) -> list[str]:
    """The console lines of ``systemInit``/``systemTask`` and ``cfAssertNormalStartTest`` at
    the boot after the failed assert ``snap``, in order; the drivers' own lines between them
    (deck, IMU, estimator, controller) are not simulated.  ``cpu_id`` is ``cpu.id0..2``; a
    release build prints "Production release"; the failed self test prints nothing after
    them (``systemTask`` loops on the "test failed" LED sequence)."""
    id0, id1, id2 = cpu_id
    lines = ["SYS: ----------------------------",
             f"SYS: {device} is up and running!",
             f"SYS: Production release {release}",
             f"SYS: I am 0x{id2:08X}{id1:08X}{id0:08X} and I have {flash_kb}KB of flash!",
             "SYS: About to run tests in system.c.",
             "SYS: The system resumed after a failed assert [WARNING]",
             snapshot_text(snap),
             "SYS: cfAssertNormalStart [FAIL]"]
    return lines
