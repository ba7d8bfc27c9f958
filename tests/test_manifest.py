"""Tests of acopfbench/data/manifest.py: the dataset folder's manifest is recorded in time linear in the
number of files (a journal line per file, folded into manifest.json as it grows), read back
exactly, and a journal line that does not verify is never trusted (benchmark:
``benchmarks/bench_manifest.py``)."""

from __future__ import annotations

import hashlib
import json
import logging
import time

import pytest

from acopfbench.data.manifest import JOURNAL, MANIFEST, Manifest
from acopfbench.data.store import DatasetStore


def entry(k: int) -> dict:
    return {"sha256": hashlib.sha256(str(k).encode()).hexdigest(), "bytes": 1000 + k}


def test_3000_files_recorded_in_under_5_s(tmp_path):
    """Timed in CPU time (user + system), so that the other jobs of a shared machine do not decide it;
    the wall time on an unloaded machine: benchmarks/bench_manifest.py (README, "Benchmarks")."""
    store = DatasetStore(tmp_path)
    t0 = time.process_time()
    for k in range(3000):
        store._record(f"shard-{k:05d}.samples.parquet", entry(k))
        assert store.manifest()[f"shard-{k:05d}.samples.parquet"] == entry(k)  # read between writes, as a build
    seconds = time.process_time() - t0
    assert seconds < 5, f"3000 manifest records took {seconds:.1f} s of CPU time"
    assert DatasetStore(tmp_path).manifest() == {f"shard-{k:05d}.samples.parquet": entry(k) for k in range(3000)}
    assert (tmp_path / MANIFEST).exists()  # the journal has been folded in as it grew


def test_compaction_folds_the_journal_into_manifest_json(tmp_path):
    m = Manifest(tmp_path)
    for k in range(5):
        m.record(f"f{k}", entry(k))
    assert (tmp_path / JOURNAL).stat().st_size > 0
    m.compact()
    assert (tmp_path / JOURNAL).stat().st_size == 0
    doc = json.loads((tmp_path / MANIFEST).read_text())
    assert doc["files"] == {f"f{k}": entry(k) for k in range(5)}
    assert Manifest(tmp_path).entries() == doc["files"] and m.read_file()[1] is None


def test_a_reader_sees_another_writers_records(tmp_path):
    writer, reader = Manifest(tmp_path), Manifest(tmp_path)
    writer.record("a", entry(1))
    assert reader.entries() == {"a": entry(1)}
    writer.record("b", entry(2))
    writer.record("a", entry(3))  # the later entry of a file wins
    assert reader.entries() == {"a": entry(3), "b": entry(2)}
    writer.compact()
    writer.record("c", entry(4))
    assert reader.entries() == {"a": entry(3), "b": entry(2), "c": entry(4)}


def test_a_journal_line_that_does_not_verify_is_not_trusted(tmp_path, caplog):
    m = Manifest(tmp_path)
    for k in range(3):
        m.record(f"f{k}", entry(k))
    lines = (tmp_path / JOURNAL).read_bytes().splitlines(keepends=True)
    lines[1] = lines[1].replace(b'"bytes": 1001', b'"bytes": 9999')  # altered, its check no longer matches
    (tmp_path / JOURNAL).write_bytes(b"".join(lines))
    with caplog.at_level(logging.WARNING):
        files = Manifest(tmp_path).entries()
    assert files == {"f0": entry(0), "f2": entry(2)}
    assert "does not verify" in caplog.text


def test_a_partly_written_line_is_read_once_complete(tmp_path):
    m = Manifest(tmp_path)
    m.record("f0", entry(0))
    reader = Manifest(tmp_path)
    assert reader.entries() == {"f0": entry(0)}
    line = (tmp_path / JOURNAL).read_bytes()
    with open(tmp_path / JOURNAL, "ab") as f:
        f.write(line[:20])  # a writer caught mid-line
    assert reader.entries() == {"f0": entry(0)}
    with open(tmp_path / JOURNAL, "ab") as f:
        f.write(line[20:])
    assert reader.entries() == {"f0": entry(0)}


@pytest.mark.parametrize("damage", [b"{ not json", b'{"format": 1, "files": {}, "digest": "0"}'])
def test_damaged_manifest_json_verifies_nothing(tmp_path, damage):
    m = Manifest(tmp_path)
    m.record("f0", entry(0))
    m.compact()
    (tmp_path / MANIFEST).write_bytes(damage)
    assert Manifest(tmp_path).entries() == {}
    assert Manifest(tmp_path).read_file()[1] is not None
