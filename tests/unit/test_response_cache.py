"""The service's history-response cache: one read per store version, stale while rebuilding."""

from __future__ import annotations

import os
import threading
import time

import pytest

from service.results import ResponseCache, ResultsNotFound


def _store(tmp_path):
    (tmp_path / "results.zarr" / "time").mkdir(parents=True)
    (tmp_path / "results.zarr" / "zarr.json").write_text("{}")
    (tmp_path / "results.zarr" / "time" / "zarr.json").write_text("{}")
    return tmp_path


def _touch(path, ns):
    os.utime(path, ns=(ns, ns))


def test_one_read_per_store_version(tmp_path):
    job = _store(tmp_path)
    cache, reads = ResponseCache(), []

    def make():
        reads.append(1)
        return f"version {len(reads)}".encode()

    assert cache.get(job, ("q",), make) == b"version 1"
    assert cache.get(job, ("q",), make) == b"version 1" and len(reads) == 1
    assert cache.get(job, ("other",), make) == b"version 2"  # another query is its own entry
    _touch(job / "results.zarr" / "time" / "zarr.json", time.time_ns() + 10**9)  # a flush
    assert cache.get(job, ("q",), make) == b"version 3"
    _touch(job / "results.zarr" / "zarr.json", time.time_ns() + 2 * 10**9)  # the status changed
    assert cache.get(job, ("q",), make) == b"version 4"
    assert (cache.hits, cache.misses) == (1, 4)


def test_no_store_is_not_found(tmp_path):
    with pytest.raises(ResultsNotFound, match="no results yet"):
        ResponseCache().get(tmp_path, ("q",), lambda: b"")


def test_bounded(tmp_path):
    job = _store(tmp_path)
    cache = ResponseCache(max_entries=3)
    for k in range(10):
        cache.get(job, (k,), lambda k=k: str(k).encode())
    assert len(cache._entries) == 3 and cache.get(job, (9,), lambda: b"again") == b"9"


def test_others_get_the_previous_version_while_one_thread_rebuilds(tmp_path):
    job = _store(tmp_path)
    cache = ResponseCache()
    cache.get(job, ("q",), lambda: b"old")
    _touch(job / "results.zarr" / "time" / "zarr.json", time.time_ns() + 10**9)
    started, release = threading.Event(), threading.Event()

    def slow_make():
        started.set()
        release.wait(5)
        return b"new"

    builder = threading.Thread(target=lambda: cache.get(job, ("q",), slow_make))
    builder.start()
    assert started.wait(5)
    calls = []
    assert cache.get(job, ("q",), lambda: calls.append(1) or b"duplicate") == b"old"
    assert calls == []  # nobody read the store a second time
    release.set()
    builder.join(5)
    assert cache.get(job, ("q",), lambda: b"unexpected") == b"new"
