"""The shared real flights, read from ``../shared/data/real_flights`` (or $CFRL_REAL_FLIGHTS)."""

from __future__ import annotations

from pathlib import Path

import pytest

from cfrl.realdata import RealFlight, load_flight, real_flights_dir, shared_flight


def _shared(name: str) -> Path:
    folder = real_flights_dir()
    if not folder.is_dir():
        pytest.fail(f"the shared real flights are missing: {folder} (set CFRL_REAL_FLIGHTS)")
    return shared_flight(name)


@pytest.fixture(scope="session")
def circle_path() -> Path:
    return _shared("circle")


@pytest.fixture(scope="session")
def helix_path() -> Path:
    return _shared("helix")


@pytest.fixture(scope="session")
def circle(circle_path: Path) -> RealFlight:
    return load_flight(circle_path)


@pytest.fixture(scope="session")
def helix(helix_path: Path) -> RealFlight:
    return load_flight(helix_path)
