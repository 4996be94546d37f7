"""The reader recovers what a damaged log holds and refuses what is not a flight log."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from cfrl.errors import LogFileError
from cfrl.telemetry import FlightRecorder, read_flight

T0 = 1_700_000_000.0
N = 300


@pytest.fixture(scope="module")
def good_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s at 100 Hz in small chunks, so cuts and corruption land in different chunks."""
    path = tmp_path_factory.mktemp("damage") / "good.mcap"
    with FlightRecorder(path, {"command": "test"}, {"gains.json": b"{}"}, chunk_size=4096) as rec:
        rec.event("trajectory_start", host_t=T0)
        for k in range(N):
            t = T0 + 0.01 * k
            rec.state((0.001 * k, 0, 1), (0.1, 0, 0), (0, 0, 0), host_t=t, onboard_ms=10 * k)
            rec.reference(0.01 * k, (0.001 * k, 0, 1), (0.1, 0, 0), host_t=t)
        rec.event("trajectory_end", host_t=T0 + 0.01 * (N - 1))
    return path


def test_cut_anywhere_reads_what_is_there_or_says_nothing_is(good_log: Path, tmp_path: Path) -> None:
    data = good_log.read_bytes()
    counts = []
    for cut in np.linspace(0, len(data) - 1, 41).astype(int):
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        try:
            log = read_flight(part)
        except LogFileError as exc:
            assert "not an MCAP file" in str(exc) or "empty" in str(exc) or "before any flight" in str(exc)
            counts.append(0)
            continue
        assert not log.complete and log.bytes_read <= cut
        assert "recovered" in log.warnings[0] and f"{len(log.state)} state samples" in log.warnings[0]
        # What was recovered is a prefix of what was written, intact.
        np.testing.assert_array_equal(log.state.pos[:, 0], 0.001 * np.arange(len(log.state)))
        assert log.info["command"] == "test"
        counts.append(len(log.state))
    assert counts == sorted(counts), "a longer prefix never recovers less"
    assert counts[0] == 0 and counts[-1] == N  # cut just before the closing magic: all data there
    assert 0 < counts[len(counts) // 2] < N


def test_a_corrupt_chunk_costs_that_chunk_only(good_log: Path, tmp_path: Path) -> None:
    with open(good_log, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes  # type: ignore[union-attr]
    assert len(chunks) >= 4
    victim = chunks[len(chunks) // 2]
    data = bytearray(good_log.read_bytes())
    # Flip a byte in the middle of the chunk's compressed payload (record framing stays intact).
    data[victim.chunk_start_offset + victim.chunk_length // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    log = read_flight(bad)
    assert not log.complete and log.corrupt_chunks == 1
    assert any("corrupt chunk" in w for w in log.warnings)
    assert 0 < len(log.state) < N
    assert log.state.pos[-1, 0] == pytest.approx(0.001 * (N - 1))  # chunks after it still read
    assert log.first_event("trajectory_end") is not None


def test_not_mcap_empty_missing_and_no_flight_are_one_clear_line(tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("stateEstimate.x,stateEstimate.y\n0.1,0.2\n")
    with pytest.raises(LogFileError, match="is not an MCAP file"):
        read_flight(text)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(LogFileError, match="is empty"):
        read_flight(empty)
    with pytest.raises(LogFileError, match="no such file"):
        read_flight(tmp_path / "missing.mcap")
    no_flight = tmp_path / "preflight-only.mcap"
    with FlightRecorder(no_flight, {"command": "cfrl fly helix"}) as rec:
        rec.event("preflight", "battery low: refused")
    with pytest.raises(LogFileError, match="holds no flight") as exc:
        read_flight(no_flight)
    assert "\n" not in str(exc.value)
