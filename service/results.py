"""Histories read from a job's results.zarr, as JSON-ready dicts or CSV text.

Readers cut every array to the rows whose `time` has been written (the writer
appends `time` last), so a store can be read while its job still runs.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import tempfile
import threading
import zipfile
from collections import OrderedDict
from contextlib import contextmanager
from pathlib import Path
from typing import Callable

import numpy as np

from engine.body_figures import body_figures
from engine.body_figures import body_names as _body_names
from engine.results import COMPONENT_LABELS, open_store, stored_scene, units_for, written_time

QUANTITIES = ("displacement", "rotation", "velocity", "force", "force_surface", "moment", "released")


class ResultsNotFound(LookupError):
    """No store yet, or no such body/quantity in it; the message says which."""


def _open(job_dir: Path):
    try:
        return open_store(job_dir / "results.zarr")
    except FileNotFoundError:
        raise ResultsNotFound("this job has no results yet (its store is made when it starts)") from None


@contextmanager
def _being_written():
    """A store its job is making (when it starts, or starts again from t = 0 after it lost
    its worker) has its groups a moment before their arrays: an array missing then is no
    results yet, not a server error (a client polling a job met a 500 there)."""
    try:
        yield
    except (KeyError, FileNotFoundError):
        raise ResultsNotFound(
            "this job's results are being written (its store is made when it starts); try again"
        ) from None


def _window(time: np.ndarray, t_start: float | None, t_end: float | None) -> np.ndarray:
    keep = np.ones(time.shape, dtype=bool)
    if t_start is not None:
        keep &= time >= t_start
    if t_end is not None:
        keep &= time <= t_end
    return keep


def _clean(values: np.ndarray) -> list:
    """Nested lists with NaN and Inf as None (JSON has neither)."""
    return [
        _clean(v) if isinstance(v, np.ndarray) else (float(v) if math.isfinite(v) else None) for v in values
    ]


def _dimension(root) -> int:
    """The store's dimension (2 or 3): its histories' units are given for it ("N", not
    "N/m in 2D, N in 3D")."""
    return int(root.attrs.get("dimension", 2))


def body_names(job_dir: Path) -> list[str]:
    return _body_names(_open(job_dir))


def body_history(
    job_dir: Path, body: str, quantity: str, t_start: float | None = None, t_end: float | None = None
) -> dict:
    """{time, values, units, components, status} of one body's quantity."""
    root = _open(job_dir)
    names = body_names(job_dir)
    if body not in names:
        listed = ", ".join(names) if names else "none"
        raise ResultsNotFound(f"body: no body named {body!r} in this job (bodies: {listed})")
    with _being_written():
        time = written_time(root)  # of a running job, the rows written whole
        n = time.size
        array = root[f"bodies/{body}/{quantity}"]
        values = np.asarray(array[:n])
    keep = _window(time, t_start, t_end)
    out = {
        "body": body,
        "quantity": quantity,
        "units": units_for(array.attrs.get("units", ""), _dimension(root)),
        "time_units": "s",
        "status": root.attrs.get("status"),
        "time": _clean(time[keep]),
    }
    if values.ndim == 2:
        out["components"] = COMPONENT_LABELS[: values.shape[1]]
    out["values"] = _clean(values[keep])
    return out


def body_peaks(job_dir: Path) -> dict:
    """What a sweep's summary reports of each body, from the rows written so far
    (engine.body_figures.body_figures)."""
    root = _open(job_dir)
    with _being_written():
        return body_figures(root)


def diagnostics(job_dir: Path, t_start: float | None = None, t_end: float | None = None) -> dict:
    root = _open(job_dir)
    with _being_written():
        time = written_time(root)
        n = time.size
        keep = _window(time, t_start, t_end)
        group = root["diagnostics"]
        series = {}
        for name, array in sorted(group.arrays()):
            units = units_for(array.attrs.get("units", ""), _dimension(root))
            series[name] = {"units": units, "values": _clean(np.asarray(array[:n])[keep])}
    return {"status": root.attrs.get("status"), "time": _clean(time[keep]), "series": series}


# The fixed measuring stations of a scene: {kind: (group, quantity)} in the store.
STATIONS = {"gauges": ("gauges", "level"), "probes": ("probes", "pressure")}


def station_history(
    job_dir: Path, kind: str, t_start: float | None = None, t_end: float | None = None
) -> dict:
    """{quantity, units, names, positions, status, time, values} of the scene's `kind` of
    station (`gauges`: water level, m, at each gauge's horizontal position; `probes`:
    pressure, Pa, at each probe point); `values` has a row per time and a column per
    station, in the order of `names`."""
    group, quantity = STATIONS[kind]
    root = _open(job_dir)
    if not stored_scene(root).get(kind):
        raise ResultsNotFound(f"{kind}: this job's scene has no {kind}")
    with _being_written():
        labels = root[f"{group}/{kind[:-1]}"].attrs
        time = written_time(root)
        n = time.size
        keep = _window(time, t_start, t_end)
        array = root[f"{group}/{quantity}"]
        values = np.asarray(array[:n])[keep]
    return {
        "quantity": quantity,
        "units": array.attrs.get("units", ""),
        "time_units": "s",
        "names": list(labels.get("names", [])),
        "positions": [list(p) for p in labels.get("positions", [])],
        "status": root.attrs.get("status"),
        "time": _clean(time[keep]),
        "values": _clean(values),
    }


def station_csv(history: dict) -> str:
    """time, then <quantity>_<station name> per station."""
    names = history["names"]
    columns = [[row[k] for row in history["values"]] for k in range(len(names))]
    header = ["time"] + [f"{history['quantity']}_{name}" for name in names]
    return to_csv(header, [history["time"]] + columns)


def to_csv(header: list[str], columns: list[list]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for row in zip(*columns):
        writer.writerow(["" if v is None else repr(v) for v in row])
    return buffer.getvalue()


def body_csv(history: dict) -> str:
    values = history["values"]
    if "components" in history:
        labels = history["components"]
        columns = [[row[k] for row in values] for k in range(len(labels))]
        header = ["time"] + [f"{history['quantity']}_{c}" for c in labels]
    else:
        columns, header = [values], ["time", history["quantity"]]
    return to_csv(header, [history["time"]] + columns)


def diagnostics_csv(data: dict) -> str:
    names = list(data["series"])
    return to_csv(["time"] + names, [data["time"]] + [data["series"][k]["values"] for k in names])


def zip_store(job_dir: Path) -> Path:
    """The whole results.zarr zipped into a temporary file (the caller deletes it)."""
    store = job_dir / "results.zarr"
    if not (store / "zarr.json").exists():
        raise ResultsNotFound("this job has no results yet (its store is made when it starts)")
    handle, name = tempfile.mkstemp(suffix=".zip", prefix="isph-store-")
    os.close(handle)
    with zipfile.ZipFile(name, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(store.rglob("*")):
            if path.is_file():
                archive.write(path, Path("results.zarr") / path.relative_to(store))
    return Path(name)


def store_version(job_dir: Path) -> tuple[int, int] | None:
    """What changes whenever the store does: the mtimes of `time`'s metadata (rewritten at
    every flush, as its shape grows) and of the root's (rewritten when the status changes)."""
    store = job_dir / "results.zarr"
    try:
        return (store / "time" / "zarr.json").stat().st_mtime_ns, (store / "zarr.json").stat().st_mtime_ns
    except FileNotFoundError:
        return None


def store_etag(job_dir: Path) -> tuple[str, float] | None:
    """An entity tag of the store's zip, and the store's last change (epoch s), from its
    version (store_version): the zip of an unchanged store is the same bytes (zipfile
    takes each entry's time from its file), so a client's copy stays good while it is."""
    version = store_version(job_dir)
    if version is None:
        return None
    digest = hashlib.sha1(repr(version).encode(), usedforsecurity=False).hexdigest()[:20]
    return f'"zip-{digest}"', max(version) / 1e9


class ResponseCache:
    """Encoded responses of history queries, kept while their store is unchanged.

    A running job's store changes about once a second (at each flush), while clients
    poll it many times a second: each distinct query is read from Zarr and encoded
    once per version of the store, by one thread; requests that arrive while it does
    get the previous version (stale by at most one flush). Bounded (least recently
    used entries go first) and safe to use from the request threads."""

    def __init__(self, max_entries: int = 256) -> None:
        self.max_entries = max_entries
        self._entries: OrderedDict = OrderedDict()
        self._lock = threading.Lock()
        self._building: dict = {}
        self.hits = 0
        self.misses = 0

    def get(self, job_dir: Path, query: tuple, make: Callable[[], bytes]) -> bytes:
        version = store_version(job_dir)
        if version is None:
            raise ResultsNotFound("this job has no results yet (its store is made when it starts)")
        key = (str(job_dir), query)
        with self._lock:
            entry = self._entries.get(key)
            if entry is not None and entry[0] == version:
                self._entries.move_to_end(key)
                self.hits += 1
                return entry[1]
            building = self._building.setdefault(key, threading.Lock())
        # One thread reads and encodes a new version; meanwhile the others asking for the
        # same query get the previous version if there is one (at most a flush old) or
        # wait for the new one, instead of all reading the store at once.
        if entry is not None and not building.acquire(blocking=False):
            return entry[1]
        if entry is None:
            building.acquire()
        try:
            with self._lock:
                entry = self._entries.get(key)
                if entry is not None and entry[0] == version:
                    self.hits += 1
                    return entry[1]
            payload = make()
            with self._lock:
                self.misses += 1
                self._entries[key] = (version, payload)
                self._entries.move_to_end(key)
                while len(self._entries) > self.max_entries:
                    old_key, _ = self._entries.popitem(last=False)
                    self._building.pop(old_key, None)
        finally:
            building.release()
        return payload


def encode_json(data: dict) -> bytes:
    return json.dumps(data, separators=(",", ":"), allow_nan=False).encode()
