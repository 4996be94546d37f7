"""Shared fixtures for the link tests: cflib's drivers with ``sim://`` registered."""

from __future__ import annotations

import pytest

# the shared scenarios assert inside a helper module: let pytest explain their failures
pytest.register_assert_rewrite("simlink_kit")


@pytest.fixture(scope="session")
def cflib_drivers() -> None:
    """cflib's drivers initialised once per test process, plus cfrl's ``sim://``."""
    import cflib.crtp
    from cflib.crtp.udpdriver import UdpDriver

    from cfrl.link import register

    if UdpDriver not in cflib.crtp.CLASSES:
        cflib.crtp.init_drivers()
    register()
    register()  # idempotent
