"""The results store `results.zarr` (Zarr v3; layout in DESIGN.md section 4).

Histories are appended in buffered blocks while the run goes, so a reader sees
a consistent prefix at any time: `time` is always flushed last, and readers cut
every history to the length of `time`.
"""

from __future__ import annotations

import json
import re
import time as _time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zarr

from . import __version__

COMPONENT_LABELS = ["x", "y", "z"]


def units_for(units: str, dim: int) -> str:
    """The units for this dimension from a store attribute such as "J (J/m in 2D)"
    or "N/m in 2D, N in 3D"; other strings unchanged."""
    both = re.fullmatch(r"\s*(.+?) in 2D,\s*(.+?) in 3D\s*", units)
    if both:
        return both.group(1) if dim == 2 else both.group(2)
    aside = re.fullmatch(r"\s*(.+?)\s*\((.+?) in 2D\)\s*", units)
    if aside:
        return aside.group(2) if dim == 2 else aside.group(1)
    return units


@dataclass(frozen=True)
class Series:
    """One history array: its path in the store, per-row shape, dimension names, units."""

    path: str
    row_shape: tuple[int, ...]
    dims: tuple[str, ...]  # without the leading "time"
    units: str


class ResultsWriter:
    """Creates the store, buffers history rows and appends them in blocks."""

    def __init__(
        self,
        path: str | Path,
        scene_json: str,
        dimension: int,
        series: list[Series],
        coordinates: dict[str, tuple[np.ndarray, dict]],
        flush_rows: int = 200,
        flush_seconds: float = 5.0,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.root = zarr.open_group(store=str(self.path), mode="w", zarr_format=3)
        # update_attributes writes zarr.json once; attrs.update would write it once per key,
        # letting a reader see a half-made change (a status without its error).
        self.root.update_attributes(
            {
                "scene": scene_json,
                "engine_version": __version__,
                "dimension": dimension,
                "status": "running",
            }
        )
        comp = self.root.create_array("component", shape=(3,), dtype="int64", dimension_names=["component"])
        comp[:] = np.arange(3)
        comp.update_attributes({"units": "1", "labels": COMPONENT_LABELS})
        for name, (values, attrs) in coordinates.items():
            arr = self.root.create_array(
                name, shape=values.shape, dtype=values.dtype, dimension_names=[name.split("/")[-1]]
            )
            if values.size:
                arr[:] = values
            arr.update_attributes(attrs)
        self.series = [Series("time", (), (), "s")] + list(series)
        self.arrays = {}
        for s in self.series:
            chunks = (1024,) + s.row_shape
            arr = self.root.create_array(
                s.path,
                shape=(0,) + s.row_shape,
                chunks=tuple(max(c, 1) for c in chunks),
                dtype="float64",
                dimension_names=("time",) + s.dims,
                fill_value=np.nan,
            )
            arr.attrs["units"] = units_for(s.units, dimension)  # this store's own: N/m in 2D
            self.arrays[s.path] = arr
        self.buffer: dict[str, list] = {s.path: [] for s in self.series}
        self.flush_rows = flush_rows
        self.flush_seconds = flush_seconds
        self._last_flush = _time.monotonic()
        self.rows_written = 0

    @classmethod
    def reopen(cls, path: str | Path, series: list[Series], rows: int, flush_seconds: float = 5.0):
        """Open an existing store to go on from its first `rows` rows (those after are cut:
        they are about to be computed again)."""
        self = cls.__new__(cls)
        self.path = Path(path)
        # Not through the consolidated metadata of the run it goes on from, which is about
        # to be stale; writing the attributes below drops it from the store.
        self.root = zarr.open_group(store=str(self.path), mode="r+", zarr_format=3, use_consolidated=False)
        self.series = [Series("time", (), (), "s")] + list(series)
        self.arrays = {}
        for s in self.series:
            arr = self.root[s.path]
            if arr.shape[0] < rows:
                raise ValueError(
                    f"{self.path}: {s.path} has {arr.shape[0]} rows, the checkpoint needs {rows}"
                )
            arr.resize((rows,) + s.row_shape)
            self.arrays[s.path] = arr
        attrs = dict(self.root.attrs)
        attrs.pop("error", None)
        attrs["status"] = "running"
        self.root.attrs.put(attrs)
        self.buffer = {s.path: [] for s in self.series}
        self.flush_rows = 200
        self.flush_seconds = flush_seconds
        self._last_flush = _time.monotonic()
        self.rows_written = rows
        return self

    def append(self, row: dict[str, object]) -> None:
        """Add one row (a value for every series path, `time` included)."""
        for s in self.series:
            self.buffer[s.path].append(np.asarray(row[s.path], dtype=float).reshape(s.row_shape))
        if (
            len(self.buffer["time"]) >= self.flush_rows
            or _time.monotonic() - self._last_flush > self.flush_seconds
        ):
            self.flush()

    def flush(self) -> None:
        count = len(self.buffer["time"])
        if count == 0:
            return
        # `time` goes last so that readers never see a time row without its data.
        for s in self.series[1:] + self.series[:1]:
            block = np.stack(self.buffer[s.path]).reshape((count,) + s.row_shape)
            self.arrays[s.path].append(block, axis=0)
            self.buffer[s.path] = []
        self.rows_written += count
        self._last_flush = _time.monotonic()

    def set_attrs(self, **attrs) -> None:
        self.root.update_attributes(attrs)

    def close(self, status: str, error: str | None = None, **attrs) -> None:
        self.flush()
        final = {"status": status, **attrs}
        if error is not None:
            final["error"] = error
        self.root.update_attributes(final)
        consolidate(self.path)


def consolidate(path: str | Path) -> None:
    """Write the consolidated metadata of a store that is no longer written to, so that
    `xarray.open_zarr(path)` reads it in one file and without a warning. Writing a
    group's attributes through a group opened without it (`use_consolidated=False`, as
    every writer here does) drops it again, so it never outlives the rows it lists."""
    with warnings.catch_warnings():
        # zarr: consolidated metadata is not yet part of the Zarr v3 specification
        warnings.simplefilter("ignore", category=UserWarning)
        zarr.consolidate_metadata(str(path))


def open_store(path: str | Path):
    """Open a results store read-only (a zarr Group)."""
    store = Path(path)
    if store.name != "results.zarr" and (store / "results.zarr").exists():
        store = store / "results.zarr"
    if not (store / "zarr.json").exists():
        raise FileNotFoundError(f"no results store at {store}")
    # The live rows, not the consolidated metadata of a store a resumed run is writing again.
    return zarr.open_group(store=str(store), mode="r", use_consolidated=False)


def written_time(root) -> np.ndarray:
    """The `time` rows written so far (s). A writer appends an array by resizing it and
    then writing the block, so a reader of a run still going can find the time array
    longer than what holds values, its last rows the fill value (0) after later times: the
    rows are cut where time stops increasing (or is not finite)."""
    time = np.asarray(root["time"][:], dtype=float)
    bad = np.flatnonzero(~np.isfinite(time[1:]) | (np.diff(time) <= 0.0))
    return time[: bad[0] + 1] if bad.size else time


def read_series(root, path: str) -> np.ndarray:
    """A history array cut to the rows whose time has been written (written_time)."""
    n = written_time(root).size
    return np.asarray(root[path][:n])


def stored_scene(root) -> dict:
    return json.loads(root.attrs["scene"])
