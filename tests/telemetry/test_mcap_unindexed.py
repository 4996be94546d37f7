"""Valid MCAP files without indexes, written by the official writer, read as complete; a whole
log with bytes appended after its closing magic is reported as exactly that (exit 3).

The files are written here by ``mcap.writer.Writer`` from a cfrl flight log's own schemas,
channels and messages, so only the writer's index options differ from a cfrl log.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import IndexType, Writer

from cfrl.cli.main import run
from cfrl.telemetry import FlightRecorder, read_flight

T0 = 1_700_000_000.0
N = 200


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("unindexed") / "src.mcap"
    with FlightRecorder(path, {"command": "test"}, {}, chunk_size=4096) as rec:
        for k in range(N):
            rec.state((0.001 * k, 0, 1), (0.1, 0, 0), (0, 0, 0), host_t=T0 + 0.01 * k,
                      onboard_ms=10 * k)
    return path


def _rewrite(src: Path, dst: Path, **options: object) -> None:
    """``src``'s messages through the official writer with ``options``."""
    with open(src, "rb") as f, open(dst, "wb") as g:
        writer = Writer(g, **options)  # type: ignore[arg-type]
        writer.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, msg in make_reader(f).iter_messages():
            assert schema is not None
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata)
            writer.add_message(channels[channel.id], msg.log_time, msg.data, msg.publish_time)
        writer.finish()


WRITERS = {
    "none-chunked": {"index_types": IndexType.NONE, "chunk_size": 2048},
    "none-unchunked": {"index_types": IndexType.NONE, "use_chunking": False},
    "none-bare": {"index_types": IndexType.NONE, "use_chunking": False, "repeat_schemas": False,
                  "repeat_channels": False, "use_statistics": False, "use_summary_offsets": False},
    "chunk-index-only": {"index_types": IndexType.CHUNK, "chunk_size": 2048},
    "message-index-only": {"index_types": IndexType.MESSAGE, "chunk_size": 2048},
}


@pytest.mark.timeout(60)
@pytest.mark.parametrize("name", sorted(WRITERS))
def test_an_index_less_file_of_the_official_writer_is_complete(
        source: Path, tmp_path: Path, name: str, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / f"{name}.mcap"
    _rewrite(source, path, **WRITERS[name])
    with open(source, "rb") as f:
        written = sum(1 for _ in make_reader(f).iter_messages())
    with open(path, "rb") as f:  # the official reader takes it whole
        assert sum(1 for _ in make_reader(f).iter_messages()) == written
    log = read_flight(path)
    assert log.complete, log.warnings
    assert log.warnings == [] and log.damage == []
    assert len(log.state) == N and log.message_count == written
    capsys.readouterr()
    assert run(["logs", "check", str(path)]) == 0
    out, err = capsys.readouterr()
    assert "complete" in out and not err.strip(), (out, err)


@pytest.mark.timeout(60)
def test_an_index_less_file_with_a_damaged_chunk_is_still_damaged(source: Path, tmp_path: Path) -> None:
    # accepting an unindexed file must not accept a broken one: a flipped byte in a chunk
    path = tmp_path / "flipped.mcap"
    _rewrite(source, path, index_types=IndexType.NONE, chunk_size=2048)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    log = read_flight(path)
    assert not log.complete and log.corrupt_chunks == 1


@pytest.mark.timeout(60)
@pytest.mark.parametrize("junk", [b"x" * 100, b"\x00", b"\x89MCAP0\r\n"])
def test_bytes_after_a_whole_log_are_called_trailing_data_not_a_missing_summary(
        source: Path, tmp_path: Path, junk: bytes, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "junk.mcap"
    path.write_bytes(source.read_bytes() + junk)
    log = read_flight(path)
    # every sample is there; the file is not complete, since readers that look for the footer
    # at the end of the file (the official reader, Foxglove) refuse it
    assert len(log.state) == N and not log.complete
    first = log.warnings[0]
    assert f"{len(junk):,} bytes of trailing data after the footer" in first, first
    assert "without its summary" not in " ".join(log.warnings)
    assert not any("closing magic" in w for w in log.warnings), log.warnings
    capsys.readouterr()
    assert run(["logs", "check", str(path)]) == 3  # exit 3: readable, but not a valid MCAP file
    err = capsys.readouterr().err
    assert "trailing data after the footer" in err and "Traceback" not in err
