"""Particle snapshots: an XDMF temporal collection that points at HDF5 datasets that exist."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from engine import build_preset, run
from engine.errors import RunStopped
from engine.geometry import BODY


def _grids(xdmf):
    root = ET.parse(xdmf).getroot()
    collection = root.find("Domain/Grid")
    assert collection.get("GridType") == "Collection" and collection.get("CollectionType") == "Temporal"
    return collection.findall("Grid")


def _check_items(grid, h5_dir):
    n = int(grid.find("Topology").get("NumberOfElements"))
    assert grid.find("Topology").get("TopologyType") == "Polyvertex"
    for item in grid.iter("DataItem"):
        file_name, dataset = item.text.strip().split(":")
        dims = tuple(int(d) for d in item.get("Dimensions").split())
        with h5py.File(h5_dir / file_name, "r") as f:
            assert f[dataset].shape == dims and dims[0] == n
    return n


def test_snapshot_series_parses_and_points_at_real_datasets(tmp_path):
    scene = build_preset("floating_box", dx=0.05, t_end=0.3, snapshot_interval=0.1)
    summary = run(scene, out=tmp_path)
    grids = _grids(tmp_path / "snapshots" / "snapshots.xdmf")
    times = [float(g.find("Time").get("Value")) for g in grids]
    assert times == pytest.approx([0.0, 0.1, 0.2, 0.3], abs=0.02)
    for grid in grids:
        assert _check_items(grid, tmp_path / "snapshots") == summary.n_particles
        names = {a.get("Name") for a in grid.findall("Attribute")}
        assert names == {"velocity", "pressure", "density", "kind", "body"}
    with h5py.File(tmp_path / "snapshots" / "snapshots.h5", "r") as f:
        last = f[sorted(f)[-1]]
        assert last["position"].shape[1] == 3 and np.all(last["position"][:, 1] == 0.0)  # x-z section
        kind, body = last["kind"][()], last["body"][()]
        assert np.all((kind == BODY) == (body >= 0))
        assert np.nanmax(last["pressure"][()]) > 1000.0  # hydrostatic water under the box
        fluid = kind == 0
        assert np.median(last["density"][()][fluid]) == pytest.approx(1000.0, rel=0.05)


def test_snapshots_after_the_checkpoint_are_dropped_on_resume(tmp_path):
    scene = build_preset("floating_box", dx=0.05, t_end=0.3, snapshot_interval=0.05, checkpoint_interval=0.1)
    straight = tmp_path / "a"
    run(scene, out=straight)

    def stop(info):
        if info["t"] > 0.17:
            raise RunStopped("test")

    run(scene, out=tmp_path / "b", progress=stop)
    run(scene, out=tmp_path / "b", resume=True)
    a = [float(g.find("Time").get("Value")) for g in _grids(straight / "snapshots" / "snapshots.xdmf")]
    b = [float(g.find("Time").get("Value")) for g in _grids(tmp_path / "b" / "snapshots" / "snapshots.xdmf")]
    assert a == b and len(a) == 7
    with (
        h5py.File(straight / "snapshots" / "snapshots.h5") as fa,
        h5py.File(tmp_path / "b" / "snapshots" / "snapshots.h5") as fb,
    ):
        assert sorted(fa) == sorted(fb)
        for name in fa:
            np.testing.assert_array_equal(fa[name]["position"][()], fb[name]["position"][()])


def test_no_snapshots_unless_asked(tmp_path):
    run(build_preset("hydrostatic_tank", dx=0.05, t_end=0.02), out=tmp_path)
    assert not (tmp_path / "snapshots").exists()


def test_isph_plot_writes_pngs(tmp_path):
    import subprocess
    import sys

    run(build_preset("floating_box", dx=0.05, t_end=0.1, snapshot_interval=0.05), out=tmp_path)
    result = subprocess.run(
        [sys.executable, "-m", "engine.cli", "plot", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    for name in ("box_force", "box_motion", "diagnostics", "snapshot"):
        png = tmp_path / "plots" / f"{name}.png"
        assert png.read_bytes().startswith(b"\x89PNG") and f"{name}: {png}" in result.stdout
    missing = subprocess.run([sys.executable, "-m", "engine.cli", "plot", str(tmp_path / "none")],
                             capture_output=True, text=True, timeout=60)  # fmt: skip
    assert missing.returncode == 2 and "no results store" in missing.stderr


def test_a_snapshots_pressure_is_the_waters_not_the_density_terms_correction():
    """The density term's part of p (state.p_density) corrects the packing and is kept out
    of the water's velocity and the bodies' force: a snapshot's pressure leaves it out too
    (with it the dam break's bottom corner read -18.5 kPa under 0.11 m of water)."""
    from engine.snapshots import snapshot_arrays

    seen = {}

    def keep(info):
        state = info["state"]
        if state.p_density.any() and "pressure" not in seen:
            seen["pressure"] = snapshot_arrays(state)["pressure"]
            seen["expected"] = state.p - state.p_density
            seen["whole"] = state.p.copy()

    run(build_preset("dam_break", dx=0.146 / 10, t_end=0.15), progress=keep)
    assert "pressure" in seen  # the density term acted
    assert np.array_equal(seen["pressure"], seen["expected"])
    assert not np.array_equal(seen["pressure"], seen["whole"])
