"""The one place that names the firmware release the simulated Crazyflie mirrors.

Its parameter and log tables (:mod:`cfrl.firmware.catalog`), memories, commanders and the
controller ports follow crazyflie-firmware at this release (for example the Mellinger
manual-mode thrust, 717fe66d, and the PID's mode-change reset, 5d287434, both in it); the
platform port's version request answers with it, as a release build does.
"""

FIRMWARE_RELEASE = "2026.08"
"""crazyflie-firmware release tag the simulation mirrors."""

FIRMWARE_COMMIT = "54f31e243a0b28b67efef5ba20dbb6d9890a5478"
"""The commit the release tag names (git rev-parse 2026.08)."""


def revision_words(commit: str = FIRMWARE_COMMIT) -> tuple[int, int]:
    """``firmware.revision0`` and ``revision1`` of a build from ``commit``.

    tools/make/versionTemplate.py:31-35 takes ``git rev-parse HEAD`` and writes its first 8 hex
    digits as the u32 ``V_REVISION_0`` and the next 4 as the u16 ``V_REVISION_1``
    (src/utils/src/version.vtpl:40-41, served read-only at :51,56).  A build from an unpacked
    archive with a build_info.json gives 0 for both (:75-86); a release built from the tag,
    as Bitcraze's CI does, gives the commit.
    """
    return int(commit[0:8], 16), int(commit[8:12], 16)
