"""Plots of a run's results (engine/plots.py): names, valid PNGs, and odd stores."""

from __future__ import annotations

import shutil
import threading

import numpy as np
import pytest
import zarr
from matplotlib.image import imread

from engine import build_preset, run
from engine.plots import PLOTS_DIR, _open, _release_time, available_plots, plot_one, plot_run

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
WASHOUT_PLOTS = ["girder_force", "girder_motion", "gauges", "probes", "diagnostics", "snapshot"]


@pytest.fixture(scope="module")
def washout(tmp_path_factory):
    """A 2D washout whose bearings give way near t = 1.55 s, with snapshots (about 4 s)."""
    out = tmp_path_factory.mktemp("washout")
    scene = build_preset("bridge_washout", dx=0.5, girder="bearing", t_end=1.8, snapshot_interval=0.6)
    summary = run(scene, out=out)
    assert summary.status == "complete"
    return out


@pytest.fixture(scope="module")
def washout_3d(tmp_path_factory):
    """A short, narrow 3D washout with snapshots (about 2 s; the bore does not reach the girder)."""
    out = tmp_path_factory.mktemp("washout_3d")
    scene = build_preset("bridge_washout", dim=3, dx=1.0, span=4.0, t_end=0.1, snapshot_interval=0.05)
    assert run(scene, out=out).status == "complete"
    return out


def assert_png(path, min_size=(200, 300)):
    """A non-empty PNG of a sensible size with more than one colour."""
    assert path.is_file() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = imread(path)
    height, width = image.shape[:2]
    assert min_size[0] <= height <= 2000 and min_size[1] <= width <= 2000
    assert (image != image[0, 0]).any(), "the image is a single colour"


def test_washout_has_every_kind_of_plot(washout):
    assert available_plots(washout) == WASHOUT_PLOTS


def test_plot_run_writes_valid_pngs(washout):
    paths = plot_run(washout)
    assert list(paths) == WASHOUT_PLOTS
    for name, path in paths.items():
        assert path == washout / PLOTS_DIR / f"{name}.png"
        assert_png(path)
    assert not [p for p in (washout / PLOTS_DIR).iterdir() if p.name.startswith(".")]  # no temporaries


def test_plot_run_makes_only_the_names_asked(washout):
    paths = plot_run(washout, names=["girder_motion"])
    assert list(paths) == ["girder_motion"]
    assert_png(paths["girder_motion"])


def test_unknown_name_raises_key_error_naming_the_available_plots(washout):
    with pytest.raises(KeyError) as info:
        plot_one(washout, "pier_force")
    message = str(info.value)
    assert "pier_force" in message
    for name in WASHOUT_PLOTS:
        assert name in message
    with pytest.raises(KeyError, match="girder_motion"):
        plot_run(washout, names=["diagnostics", "nonsense"])


def test_directory_without_a_store_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        available_plots(tmp_path)
    with pytest.raises(FileNotFoundError):
        plot_one(tmp_path, "diagnostics")
    with pytest.raises(FileNotFoundError):
        plot_run(tmp_path)


def test_run_without_bodies_gives_its_stations_and_diagnostics(tmp_path):
    run(build_preset("hydrostatic_tank", dx=0.05, t_end=0.05), out=tmp_path)
    assert available_plots(tmp_path) == ["gauges", "probes", "diagnostics"]
    paths = plot_run(tmp_path)
    assert list(paths) == ["gauges", "probes", "diagnostics"]
    for path in paths.values():
        assert_png(path)
    with pytest.raises(KeyError, match="diagnostics"):
        plot_one(tmp_path, "snapshot")


def test_store_with_one_row(tmp_path):
    run(build_preset("floating_box", dx=0.05), out=tmp_path, max_steps=0)
    assert _open(tmp_path).time.size == 1
    paths = plot_run(tmp_path)
    assert list(paths) == ["box_force", "box_motion", "gauges", "diagnostics"]
    for path in paths.values():
        assert_png(path)


def test_release_time_from_the_released_flag_while_running(washout, tmp_path):
    """Without the `release_times` attribute (a running store), the first released row."""
    recorded = _release_time(_open(washout), "girder")
    assert recorded is not None and 1.3 < recorded < 1.8
    copy = shutil.copytree(washout, tmp_path / "run")
    root = zarr.open_group(str(copy / "results.zarr"), mode="r+")
    attrs = dict(root.attrs)
    del attrs["release_times"]
    attrs["status"] = "running"
    root.attrs.put(attrs)
    dt = float(np.nanmax(root["diagnostics/dt"][:]))
    assert _release_time(_open(copy), "girder") == pytest.approx(recorded, abs=dt)


def test_nan_and_zero_values_do_not_break_the_plots(washout, tmp_path):
    copy = shutil.copytree(washout, tmp_path / "run")
    root = zarr.open_group(str(copy / "results.zarr"), mode="r+")
    n = root["time"].shape[0]
    root["bodies/girder/force"][:] = np.nan
    root["bodies/girder/rotation"][: n // 2] = np.nan
    root["diagnostics/ppe_residual"][:] = 0.0
    root["diagnostics/density_error"][:] = np.nan
    root["diagnostics/kinetic_energy"][: n // 2] = np.nan
    paths = plot_run(copy, names=["girder_force", "girder_motion", "diagnostics"])
    for path in paths.values():
        assert_png(path)


def test_plots_from_several_threads(washout):
    results, errors = [], []

    def work(name):
        try:
            results.append(plot_one(washout, name))
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [
        threading.Thread(target=work, args=(name,)) for name in ("girder_motion",) * 2 + ("girder_force",)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors
    for path in results:
        assert_png(path)


def test_3d_run_plots(washout_3d):
    assert available_plots(washout_3d) == WASHOUT_PLOTS
    paths = plot_run(washout_3d)
    for path in paths.values():
        assert_png(path)


def test_station_plots_have_a_line_per_gauge_and_probe_named_as_in_the_scene(washout):
    from engine.plots import _makers

    run_ = _open(washout)
    for key in ("gauges", "probes"):
        figure = _makers(run_)[key]()
        labels = [line.get_label() for line in figure.axes[0].get_lines()]
        names = [station["name"] for station in run_.scene[key]]
        assert labels[: len(names)] == names, (key, labels)
        assert any(label.startswith("bearing release") for label in labels)  # the washout's girder gave way


def test_the_release_time_is_named_once_in_the_legend_and_nowhere_else_on_the_axes(washout):
    """The release line's legend entry gives its time; no note beside the line repeats it
    (it ran into the legend's box)."""
    from engine.plots import _makers

    for name in ("girder_force", "girder_motion"):
        top = _makers(_open(washout))[name]().axes[0]
        legend = [text.get_text() for text in top.get_legend().get_texts()]
        assert sum(text.startswith("bearing release, t = ") for text in legend) == 1, (name, legend)
        assert not [text.get_text() for text in top.texts if "t = " in text.get_text()], name


def test_the_force_plots_legends_stand_beside_their_axes_not_over_the_capacity_lines(washout):
    """Inside the axes, loc="best" put the force's legend over the bearing capacity lines
    (horizontal lines it does not see): the legends stand to the right of the axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from engine.plots import _makers

    figure = _makers(_open(washout))["girder_force"]()
    renderer = FigureCanvasAgg(figure).get_renderer()
    figure.draw(renderer)
    legends = [ax for ax in figure.axes if ax.get_legend() is not None]
    assert figure.axes[0] in legends
    for ax in legends:
        assert ax.get_legend().get_window_extent(renderer).x0 >= ax.get_window_extent(renderer).x1


def test_the_force_plots_running_mean_while_held_is_the_titles_not_the_free_girders(washout):
    """A centred 0.1 s window up to half a window before the release averages in the free
    girder's force (the line reached 190 kN/m where the title's mean while held read 157):
    the line breaks across the release, and its held part peaks at the title's mean."""
    import re

    from engine.plots import _makers

    run_ = _open(washout)
    released = _release_time(run_, "girder")
    assert released is not None  # the fixture's girder gives way
    top = _makers(run_)["girder_force"]().axes[0]
    line = next(line for line in top.get_lines() if line.get_label().startswith("F_x, 0.1 s mean"))
    t, f = (np.asarray(a, dtype=float) for a in line.get_data())
    held = (t < released) & np.isfinite(f)
    title = re.search(r"0\.1 s mean ([0-9.e+]+) kN/m", top.get_title()).group(1)
    assert held.any() and np.nanmax(f[held]) == pytest.approx(float(title), rel=1e-3)
    assert np.isnan(f[np.abs(t - released) < 0.05 - 1e-9]).all()


def test_the_density_panel_shows_the_bulks_median_beside_the_largest(washout):
    """The largest density error is the cut supports' under the surface (10-17%); the run's
    quality line gives the bulk's median: the panel draws both, the same rows as stored."""
    from engine.plots import _makers

    run_ = _open(washout)
    panel = _makers(run_)["diagnostics"]().axes[3]
    lines = {line.get_label(): np.asarray(line.get_ydata(), dtype=float) for line in panel.get_lines()}
    assert set(lines) == {"largest (the rows under the surface)", "median (the bulk)"}, set(lines)
    median = np.asarray(run_.series("diagnostics/density_error_median"), dtype=float)
    shown = np.isfinite(lines["median (the bulk)"])
    assert shown.sum() > 0.9 * median.size
    assert np.array_equal(lines["median (the bulk)"][shown], median[shown])


def test_the_bearing_plot_draws_the_shapes_capacity_where_the_particles_weigh_more_than_5_percent_off(
    washout,
):
    from engine.plots import _makers

    # at dx 0.5 m the washout's girder weighs 1.22 times its section
    labels = [line.get_label() for line in _makers(_open(washout))["girder_force"]().axes[0].get_lines()]
    assert "bearing capacity" in labels
    assert "capacity with the shape's weight (the run's is 1.22 times it)" in labels


def test_the_bearing_plot_gives_each_line_of_bearings_its_reaction_while_they_hold(washout):
    from engine.body_figures import body_figures
    from engine.plots import _makers
    from engine.results import open_store

    figure = _makers(_open(washout))["girder_force"]()
    assert len(figure.axes) == 3  # force, moment, and the lines' reactions
    lines = {line.get_label(): line for line in figure.axes[2].get_lines()}
    upstream, downstream = (
        lines[f"{end} line (x_c {sign} 4.6 m)"] for end, sign in (("upstream", "-"), ("downstream", "+"))
    )
    assert "a line lifts" in lines
    root = open_store(washout)
    attrs = root.attrs["bodies"]["girder"]
    weight = attrs["mass"] * 9.81 / 1e3  # kN/m
    # at rest both lines carry half the weight; held, the two always share the net load
    assert upstream.get_ydata()[0] == pytest.approx(weight / 2) == downstream.get_ydata()[0]
    times = upstream.get_xdata()
    release = body_figures(root)["girder"]["release_time"]
    assert times[-1] == pytest.approx(release)  # drawn while the bearings held, to the release
    # the lowest reaction is the largest lift share: (W/2 - R)/(W/2), no uplift capacity
    lowest = np.minimum(upstream.get_ydata(), downstream.get_ydata())[1:-1]
    share = body_figures(root)["girder"]["bearing_lift_utilisation"]
    assert (weight / 2 - lowest.min()) / (weight / 2) == pytest.approx(share, rel=1e-9)


def test_a_fixed_girder_has_no_reaction_panel(tmp_path):
    from engine.plots import _makers

    assert (
        run(build_preset("bridge_washout", dx=1.0, girder="fixed", t_end=0.2), out=tmp_path).status
        == "complete"
    )
    assert len(_makers(_open(tmp_path))["girder_force"]().axes) == 2


def test_a_lone_probe_is_named_in_a_legend(tmp_path):
    from engine.plots import _makers

    scene = build_preset("dam_break", dx=0.02, t_end=0.02)
    assert len(scene.probes) == 1 and run(scene, out=tmp_path).status == "complete"
    legend = _makers(_open(tmp_path))["probes"]().axes[0].get_legend()
    assert legend is not None and [text.get_text() for text in legend.get_texts()] == [scene.probes[0].name]
