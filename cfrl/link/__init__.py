"""cflib transports to the simulated Crazyflie: the ``sim://`` driver and the UDP server.

``register()`` (idempotent) appends :class:`~cfrl.link.sim_driver.SimDriver` to
``cflib.crtp.CLASSES``, so after ``cflib.crtp.init_drivers()`` (before or after, either
order) ``SyncCrazyflie('sim://…')`` reaches a simulated drone in-process.  Each
``open_link`` on ``sim://`` powers on a fresh drone; ``cfrl sim serve``
(:class:`~cfrl.link.udp_server.SimServer`) keeps one drone alive across client connections
for any cflib program at ``udp://127.0.0.1:19850``.

URI options (``sim://?deck=lighthouse&loss=0.05``) and their ``cfrl sim serve`` flags are
described in :mod:`cfrl.firmware.options`; the faults in :mod:`cfrl.link.faults`.  What the
simulated drone does (parameters, logs, commander, supervisor, estimator models, the
``simTruth`` ground-truth log group) is described in :mod:`cfrl.firmware`.
"""

from __future__ import annotations

import cflib.crtp

from cfrl.link.sim_driver import SimDriver


def sim_lateness(cf: object) -> dict[str, int] | None:
    """For a Crazyflie (cflib) connected over ``sim://``: the simulated drone's late and skipped
    ms and its firmware errors so far (:class:`cfrl.firmware.realtime.Lateness`); None on any
    other link (``cfrl sim serve`` prints its own when it stops)."""
    link = getattr(cf, "link", None)
    return link.lateness() if isinstance(link, SimDriver) else None


def sim_setpoint_journal(cf: object) -> list[tuple[int, tuple[float, ...]]] | None:
    """For a Crazyflie (cflib) connected over ``sim://``: (tick ms, position m) of every
    streamed setpoint the simulated drone accepted, in order, on its own clock; None on any
    other link."""
    link = getattr(cf, "link", None)
    return link.setpoint_journal() if isinstance(link, SimDriver) else None


def sim_hl_journal(cf: object) -> list[tuple[int, int, int]] | None:
    """For a Crazyflie connected over ``sim://``: (tick ms, command byte, errno) of every
    high-level command the simulated drone ran, in order, on its own clock; None elsewhere."""
    link = getattr(cf, "link", None)
    return link.hl_journal() if isinstance(link, SimDriver) else None


def register() -> None:
    """Put the ``sim://`` driver into cflib's driver list (once)."""
    if SimDriver not in cflib.crtp.CLASSES:
        cflib.crtp.CLASSES.append(SimDriver)


__all__ = ["SimDriver", "register", "sim_hl_journal", "sim_lateness", "sim_setpoint_journal"]
