"""The results store: layout, metadata, and what a failed run leaves behind."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest
import xarray as xr
import zarr

import engine
from engine.errors import SimulationError
from engine.presets import build_preset
from engine.results import ResultsWriter, Series, open_store, read_series, stored_scene, units_for
from engine.run import run
from engine.scene import load_scene
from engine.step import Stepper
from engine.workers import checked_threads

L = 0.146
DX = L / 10
T_END = 0.02
DIAGNOSTICS = (
    "dt",
    "ppe_iterations",
    "ppe_residual",
    "density_error",
    "kinetic_energy",
    "n_fluid",
    "wall_seconds",
    "front_x",
)
COORDINATES = {"component", "gauges/gauge", "probes/probe"}


@pytest.fixture(scope="module")
def complete(tmp_path_factory):
    out = tmp_path_factory.mktemp("dam_break")
    scene = build_preset("dam_break", dx=DX, t_end=T_END)
    summary = run(scene, out=out)
    assert summary.status == "complete", summary.error
    return scene, summary, out / "results.zarr"


def _open(path, group=None):
    return xr.open_zarr(path, consolidated=False, group=group)


def _zarr_arrays(group, prefix=""):
    for name, arr in group.arrays():
        yield prefix + name, arr
    for name, sub in group.groups():
        yield from _zarr_arrays(sub, prefix + name + "/")


def test_root_attributes(complete):
    scene, summary, path = complete
    root = _open(path)
    attrs = root.attrs
    assert attrs["status"] == "complete"
    assert "error" not in attrs
    assert attrs["engine_version"] == engine.__version__
    assert attrs["dimension"] == 2
    stored = json.loads(attrs["scene"])
    assert load_scene(stored) == scene
    assert "stage_seconds" in attrs
    stages = attrs["stage_seconds"]
    stepper = Stepper(scene, engine.effects.build_effects(scene))
    assert set(stages) == {name for name, _ in stepper.stages}
    assert all(v >= 0.0 for v in stages.values())
    assert attrs["steps"] == summary.steps
    assert attrs["n_particles"] == summary.n_particles
    assert attrs["threads"] == summary.threads == checked_threads(None)


def test_component_coordinate(complete):
    _scene, _summary, path = complete
    root = _open(path)
    np.testing.assert_array_equal(root["component"].values, [0, 1, 2])


def test_every_array_has_units_and_time_first(complete):
    _scene, _summary, path = complete
    group = zarr.open_group(store=str(path), mode="r")
    seen = set()
    for name, arr in _zarr_arrays(group):
        seen.add(name)
        assert "units" in arr.attrs, name
        assert isinstance(arr.attrs["units"], str) and arr.attrs["units"], name
        assert " in 2D" not in arr.attrs["units"] and " in 3D" not in arr.attrs["units"], (name, arr.attrs)
        dims = arr.metadata.dimension_names
        assert dims is not None and len(dims) == arr.ndim, name
        if name in COORDINATES:
            assert dims == (name.split("/")[-1],), name
        else:
            assert dims[0] == "time", name
    for key in DIAGNOSTICS:
        assert f"diagnostics/{key}" in seen
    assert {"time", "gauges/level", "probes/pressure"} <= seen
    assert COORDINATES <= seen


def test_xarray_groups_and_lengths(complete):
    scene, summary, path = complete
    root = _open(path)
    time = root["time"].values
    assert time.size == summary.steps + 1  # one row at t = 0 and one per step
    assert time[0] == 0.0
    assert time[-1] == pytest.approx(T_END, rel=1e-12)
    assert np.all(np.diff(time) > 0)
    diag = _open(path, "diagnostics")
    for key in DIAGNOSTICS:
        assert key in diag.data_vars, key
        assert diag[key].dims == ("time",)
        assert diag[key].shape == time.shape, key
        assert "units" in diag[key].attrs or "units" in diag[key].encoding, key
    gauges = _open(path, "gauges")
    assert gauges["level"].shape == (time.size, len(scene.gauges))
    assert gauges["level"].dims == ("time", "gauge")
    assert gauges["gauge"].attrs["names"] == [g.name for g in scene.gauges]
    probes = _open(path, "probes")
    assert probes["pressure"].shape == (time.size, len(scene.probes))
    assert probes["pressure"].dims == ("time", "probe")
    assert probes["probe"].attrs["names"] == [p.name for p in scene.probes]


def test_history_values_are_consistent(complete):
    scene, _summary, path = complete
    time = _open(path)["time"].values
    diag = _open(path, "diagnostics")
    dt = diag["dt"].values
    assert dt[0] == 0.0
    np.testing.assert_allclose(dt[1:], np.diff(time), rtol=1e-9, atol=1e-15)
    # the column is L wide and 2L high: 10 x 20 particles at dx = L/10
    np.testing.assert_array_equal(diag["n_fluid"].values, 200.0)
    assert diag["kinetic_energy"].values[0] == 0.0
    assert np.all(diag["kinetic_energy"].values[1:] > 0.0)
    assert diag["front_x"].values[0] == pytest.approx(L - 0.5 * DX, rel=1e-12)
    assert np.all(diag["ppe_residual"].values[1:] <= scene.numerics.ppe_rtol * 1.0001)
    assert np.all(diag["ppe_iterations"].values[1:] >= 1)
    assert np.all(np.diff(diag["wall_seconds"].values) >= 0)
    level0 = _open(path, "gauges")["level"].values[0]
    # gauge at x = L/2 sees the full column (2L); the others are dry at t = 0
    assert level0[0] == pytest.approx(2 * L, rel=1e-12)
    assert np.isnan(level0[1:]).all()


def test_reader_helpers(complete):
    scene, summary, path = complete
    root = open_store(path.parent)
    assert load_scene(stored_scene(root)) == scene
    assert read_series(root, "diagnostics/dt").shape == (summary.steps + 1,)
    with pytest.raises(FileNotFoundError):
        open_store(path.parent / "nowhere")


# --- a run that fails part-way --------------------------------------------------


def test_failed_run_keeps_rows(tmp_path, monkeypatch):
    calls = {"n": 0}
    original = Stepper._checks
    fail_on = 3

    def failing_checks(self, ctx):
        original(self, ctx)
        calls["n"] += 1
        if calls["n"] == fail_on:
            raise SimulationError("forced failure for the test")

    monkeypatch.setattr(Stepper, "_checks", failing_checks)
    scene = build_preset("dam_break", dx=DX, t_end=T_END)
    summary = run(scene, out=tmp_path)
    assert summary.status == "failed"
    assert summary.error == "forced failure for the test"
    assert summary.steps == fail_on - 1
    path = tmp_path / "results.zarr"
    root = _open(path)
    assert root.attrs["status"] == "failed"
    assert root.attrs["error"] == "forced failure for the test"
    assert "stage_seconds" in root.attrs
    time = root["time"].values
    assert time.size >= 1
    assert time.size == fail_on  # the t = 0 row and each completed step
    assert time[0] == 0.0 and np.all(np.diff(time) > 0)
    diag = _open(path, "diagnostics")
    for key in DIAGNOSTICS:
        assert diag[key].shape == time.shape
        assert np.isfinite(diag[key].values[1:]).all() or key == "front_x"
    assert _open(path, "gauges")["level"].shape[0] == time.size


def _consolidated(path) -> bool:
    return "consolidated_metadata" in json.loads((path / "zarr.json").read_text())


def test_a_finished_store_opens_with_xarray_defaults_and_no_warning(complete):
    _scene, summary, path = complete
    assert _consolidated(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # xarray warns when it falls back from consolidated metadata
        root = xr.open_zarr(path)
        diagnostics = xr.open_zarr(path, group="diagnostics")
    assert root.attrs["status"] == "complete" and root.sizes["time"] == summary.steps + 1
    assert diagnostics["dt"].shape == (summary.steps + 1,)


def test_going_on_from_a_checkpoint_drops_the_stale_consolidated_metadata(complete, tmp_path):
    _scene, summary, path = complete
    copy = tmp_path / "results.zarr"
    shutil.copytree(path, copy)
    series = [Series("diagnostics/dt", (), (), "s")]
    writer = ResultsWriter.reopen(copy, series, rows=3)
    # while the run goes on, readers see the live rows, not the finished run's listing
    assert not _consolidated(copy)
    assert open_store(copy)["time"].shape == (3,) and open_store(copy).attrs["status"] == "running"
    writer.append({"time": 1.0, "diagnostics/dt": 0.1})
    writer.close("complete")
    assert _consolidated(copy)
    reread = xr.open_zarr(copy)
    assert reread.sizes["time"] == 4 and reread.attrs["status"] == "complete"


def test_a_reader_of_a_running_store_sees_only_the_rows_written_whole(tmp_path):
    """A writer appends by resizing an array and then writing it, so a reader can meet a
    time array whose last rows are still its fill value: written_time cuts them, and so
    do read_series and the body figures that read it."""
    import zarr

    from engine.results import read_series, written_time

    root = zarr.open_group(str(tmp_path / "r.zarr"), mode="w", zarr_format=3)
    time = root.create_array("time", shape=(5,), dtype="float64", fill_value=0.0)
    time[:3] = [0.0, 0.1, 0.2]  # rows 3 and 4 resized in but not written yet
    force = root.create_array("force", shape=(5,), dtype="float64", fill_value=0.0)
    force[:5] = [0.0, 1.0, 2.0, 3.0, 4.0]
    np.testing.assert_array_equal(written_time(root), [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(read_series(root, "force"), [0.0, 1.0, 2.0])


@pytest.mark.parametrize(
    ("units", "dim", "expected"),
    [
        ("N/m in 2D, N in 3D", 2, "N/m"),
        ("N/m in 2D, N in 3D", 3, "N"),
        ("N m/m in 2D, N m in 3D", 3, "N m"),
        ("J (J/m in 2D)", 2, "J/m"),
        ("J (J/m in 2D)", 3, "J"),
        ("m/s", 3, "m/s"),
    ],
)
def test_units_for_gives_a_histories_units_in_the_stores_dimension(units, dim, expected):
    """What the plots label and the service's histories report: a 3D job's force is in N."""
    assert units_for(units, dim) == expected


@pytest.mark.parametrize("dim, force, energy", [(2, "N/m", "J/m"), (3, "N", "J")])
def test_a_store_gives_its_own_dimensions_units(tmp_path, dim, force, energy):
    """A 2D store says N/m, a 3D one N (DESIGN.md section 4), not "N/m in 2D, N in 3D"."""
    scene = (
        build_preset("floating_box", dx=0.05, t_end=0.01)
        if dim == 2
        else build_preset("hydrostatic_tank", dim=3, dx=0.1, t_end=0.005)
    )
    run(scene, out=tmp_path)
    root = zarr.open_group(store=str(tmp_path / "results.zarr"), mode="r")
    assert root["diagnostics/kinetic_energy"].attrs["units"] == energy
    if dim == 2:
        assert root["bodies/box/force"].attrs["units"] == force
        assert root["bodies/box/moment"].attrs["units"] == "N m/m"


def test_a_store_without_bodies_lists_none(complete):
    """The root attribute `bodies` is there, empty, for a scene without bodies (README)."""
    _scene, _summary, path = complete
    assert zarr.open_group(store=str(path), mode="r").attrs["bodies"] == {}


def test_an_output_interval_far_below_the_step_records_every_step_and_does_not_hang():
    """A history_interval of 1e-308 s, added one at a time to the next row's time, never
    moved it and the run hung (found by the OpenAPI fuzz's estimate, then run by hand: an
    hour on a 0.05 s tank). Now a row at every step; intervals of a few steps advance as
    before, by repeated addition."""
    import subprocess
    import sys

    from engine.run import _advance

    assert _advance(0.1, 0.1, 0.25) == 0.1 + 0.1 + 0.1  # the same float as before
    assert _advance(0.0, 0.02, 0.0) == 0.02
    code = (
        "from engine import build_preset, run;"
        "s = run(build_preset('hydrostatic_tank', dx=0.05, t_end=0.05, history_interval=1e-308),"
        " max_steps=5);"
        "print(s.steps, len(s.history['time']))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    steps, rows = (int(v) for v in done.stdout.split()[-2:])
    assert steps == 5 and rows == steps + 1, done.stdout
