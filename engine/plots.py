"""PNG figures of a run's results, written to `DIR/plots/<name>.png`.

Reads `DIR/results.zarr` (histories, cut to the rows whose time is written, so a
running store can be plotted) and, when there are any, `DIR/snapshots/snapshots.h5`.
The plots a run can have (`available_plots`) are, by name:

- `<body>_force`: fluid force on the body (kN/m in 2D, kN in 3D), with the streamwise
  force's running mean over engine.forces.DESIGN_WINDOW, and its moment
  (kN m/m about y in 2D, kN m for x, y, z in 3D) against time; for a body on bearings,
  their sliding capacity beside the force, and a third panel with each line of bearings'
  reaction while they hold and the pull at which a line lifts;
- `<body>_motion`: displacement (m) and rotation (degrees) of the body against time;
- `diagnostics`: time step, PPE iterations and residual, density error, kinetic
  energy and number of fluid particles against time;
- `snapshot`: the last particle snapshot in the x-z view, fluid coloured by pressure.

In 2D only the x and z components of forces and displacements are drawn (y is 0) and
only the y component of moments and rotations. A bearing release is a dashed vertical
line labelled with its time. Figures are made with `matplotlib.figure.Figure` and the
Agg canvas directly: no pyplot, no global backend switch. Matplotlib is still not
thread-safe throughout (its mathtext parser, used for log-axis tick labels and the
component symbols, is shared), so making and saving a figure holds `_DRAW_LOCK`:
plotting from several threads (the web service) is safe, one figure at a time. Each
PNG is written to a temporary file in `DIR/plots/` and renamed into place, so a
reader never sees half a file.
"""

from __future__ import annotations

import json
import os
import re
import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .body_figures import (
    bearing_lever,
    horizontal_force,
    rows_stood,
    scene_gravity,
    settled_bearing_force,
    settled_bearing_pitch,
    unseated_time,
    weighs_off_its_shape,
)
from .effects.bodies import line_reactions, sliding_capacity
from .forces import DESIGN_WINDOW, centred_running_mean
from .results import COMPONENT_LABELS, open_store, read_series, units_for
from .run_directory import PLOTS_DIR

PLOT_NAMES = ("<body>_force", "<body>_motion", "diagnostics", "snapshot")
"""The kinds of plot, with `<body>` standing for each body's name; `available_plots`
gives the names for a given run."""

SNAPSHOT_FILE = Path("snapshots") / "snapshots.h5"
DPI = 120
_DRAW_LOCK = threading.Lock()  # serialises matplotlib work across threads (see above)
FLUID, WALL, BODY = 0, 1, 2

# (series under diagnostics/, axis label, log y when the values allow it)
DIAGNOSTIC_PANELS = (
    ("dt", "time step", False),
    ("ppe_iterations", "PPE iterations", False),
    ("ppe_residual", "PPE residual", True),
    ("density_error", "density error", True),
    ("kinetic_energy", "kinetic energy", False),
    ("n_fluid", "fluid particles", False),
)
# Panels that draw a second series with the first: {series: (its companion, the first's
# label, the companion's)}. The largest density error is set by the rows just below the
# surface, whose kernel sums are cut; the run's quality line gives the bulk's median.
DIAGNOSTIC_COMPANIONS = {
    "density_error": ("density_error_median", "largest (the rows under the surface)", "median (the bulk)"),
}


@dataclass(frozen=True)
class _Run:
    """An opened run: its directory, results store, time axis (s) and dimension."""

    directory: Path
    root: object  # zarr.Group, read-only
    time: np.ndarray
    dim: int
    scene: dict

    def series(self, path: str) -> np.ndarray | None:
        """The history at `path` as floats cut to the written rows, or None if absent."""
        if path not in self.root:
            return None
        return read_series(self.root, path).astype(float)

    def units(self, path: str) -> str:
        return str(self.root[path].attrs.get("units", "")) if path in self.root else ""


# --- public API ---------------------------------------------------------------------


def available_plots(directory: str | Path) -> list[str]:
    """The names of the plots this run can have (FileNotFoundError if it has no store)."""
    return list(_makers(_open(directory)))


def plot_one(directory: str | Path, name: str) -> Path:
    """Make the plot `name` of the run in `directory`; returns the PNG's path.

    KeyError (naming the available plots) for a name this run cannot have;
    FileNotFoundError if the directory has no results store."""
    run = _open(directory)
    return _render(run, _makers(run), name)


def plot_run(directory: str | Path, names: list[str] | None = None) -> dict[str, Path]:
    """Make the plots `names` (all available ones by default) of the run in `directory`.

    Returns {plot name: PNG path}, the PNGs being in `directory/plots/`. Every name is
    checked before any plot is made (KeyError as in `plot_one`)."""
    run = _open(directory)
    makers = _makers(run)
    wanted = list(makers) if names is None else list(names)
    for name in wanted:
        _check_name(makers, name)
    return {name: _render(run, makers, name) for name in wanted}


# --- opening, naming, saving ----------------------------------------------------------


def _open(directory: str | Path) -> _Run:
    """Open a run directory (or its results.zarr) for plotting."""
    directory = Path(directory)
    if directory.name == "results.zarr":
        directory = directory.parent
    root = open_store(directory / "results.zarr")
    try:
        scene = json.loads(root.attrs.get("scene", "{}"))
    except (TypeError, ValueError):
        scene = {}
    dim = int(root.attrs.get("dimension", scene.get("dim", 2)))
    time = read_series(root, "time").astype(float)
    return _Run(directory, root, time, dim, scene)


def _body_names(run: _Run) -> list[str]:
    """Bodies with histories in the store, in the scene's order where it is known."""
    if "bodies" not in run.root:
        return []
    stored = set(run.root["bodies"].group_keys())
    ordered = [b.get("name") for b in run.scene.get("bodies", []) if b.get("name") in stored]
    return ordered + sorted(stored - set(ordered))


def _snapshot_file(run: _Run) -> Path | None:
    """The snapshot file if it holds at least one snapshot, else None."""
    path = run.directory / SNAPSHOT_FILE
    if not path.is_file():
        return None
    try:
        with h5py.File(path, "r") as f:
            return path if any(k.startswith("snapshot_") for k in f) else None
    except OSError:
        return None


def _makers(run: _Run) -> dict[str, Callable[[], Figure]]:
    """{plot name: function making its figure} for the plots this run can have."""
    makers: dict[str, Callable[[], Figure]] = {}
    for body in _body_names(run):
        makers[f"{body}_force"] = lambda body=body: _force_figure(run, body)
        makers[f"{body}_motion"] = lambda body=body: _motion_figure(run, body)
    for key, (path, _label, _scale) in STATION_PLOTS.items():
        if run.scene.get(key) and path in run.root:
            makers[key] = lambda key=key: _stations_figure(run, key)
    makers["diagnostics"] = lambda: _diagnostics_figure(run)
    snapshots = _snapshot_file(run)
    if snapshots is not None:
        makers["snapshot"] = lambda: _snapshot_figure(run, snapshots)
    return makers


def _check_name(makers: dict, name: str) -> None:
    if name not in makers:
        raise KeyError(f"no plot {name!r} for this run; available plots: {', '.join(makers)}")


def _render(run: _Run, makers: dict[str, Callable[[], Figure]], name: str) -> Path:
    """Make the figure `name` and save it as DIR/plots/<name>.png."""
    _check_name(makers, name)
    with _DRAW_LOCK:
        fig = makers[name]()
        return _save(fig, run.directory / PLOTS_DIR / f"{_file_stem(name)}.png")


def _file_stem(name: str) -> str:
    """A plot name made safe as a file name."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def _save(fig: Figure, path: Path) -> Path:
    """Write `fig` as a PNG at `path` (via a temporary file and a rename) and release it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    # A fresh name per call (not mkstemp, which would make the file private to the user).
    tmp = path.with_name(f".{path.stem}.{uuid.uuid4().hex}.png")
    try:
        with open(tmp, "xb") as f:
            fig.savefig(f, format="png", dpi=DPI)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        fig.clear()
    return path


# --- helpers shared by the time-history plots -----------------------------------------


def _shown_components(dim: int, rotational: bool) -> list[int]:
    """Component indices to draw: in 2D x, z for vectors and y for rotations/moments."""
    if dim == 3:
        return [0, 1, 2]
    return [1] if rotational else [0, 2]


def _columns(values: np.ndarray | None, n: int) -> np.ndarray:
    """A (n, 3) history (NaN where absent)."""
    if values is None or values.ndim != 2 or values.shape[0] != n:
        return np.full((n, 3), np.nan)
    return values


def _lines(ax, time: np.ndarray, values: np.ndarray, components: list[int], symbol: str) -> None:
    """Draw the chosen components of a (n, 3) history against time (s)."""
    marker = "o" if time.size < 3 else None
    for c in components:
        ax.plot(time, values[:, c], marker=marker, ms=4, label=f"${symbol}_{COMPONENT_LABELS[c]}$")


def _release_time(run: _Run, body: str) -> float | None:
    """When the body's bearings gave way (s), or None.

    From the `release_times` root attribute once the run has ended, else from the
    first row where `bodies/<body>/released` is 1."""
    recorded = run.root.attrs.get("release_times")
    if isinstance(recorded, dict) and body in recorded:
        value = recorded[body]
        return float(value) if value is not None and np.isfinite(value) else None
    released = run.series(f"bodies/{body}/released")
    if released is None:
        return None
    rows = np.flatnonzero(released > 0.5)
    return float(run.time[rows[0]]) if rows.size else None


def _mark_release(axes: list, t_release: float | None) -> None:
    """A dashed vertical line at the release time on each axes, labelled on the first: its
    legend names the time (a note beside the line said it again, and ran into the legend
    where the legend's box reached the line)."""
    if t_release is None:
        return
    for k, ax in enumerate(axes):
        label = f"bearing release, t = {t_release:.3g} s" if k == 0 else None
        ax.axvline(t_release, color="k", ls="--", lw=1.0, label=label)


def _finish(axes: list, xlabel: str = "time (s)", beside: bool = False, lone: bool = False) -> None:
    """Grid on every axes, a legend where there are several labelled lines (or one, with
    `lone`: a lone station is named too), x label below. `beside`: the legends stand to the
    right of the axes, not in them, where loc="best" would cover horizontal lines it does
    not see as lines under it (the force plot's capacity lines)."""
    placement = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0) if beside else {}
    for ax in axes:
        ax.grid(True, alpha=0.4)
        handles, _ = ax.get_legend_handles_labels()
        if len(handles) > (0 if lone else 1):
            ax.legend(**({"loc": "best"} | placement), fontsize=8)
    axes[-1].set_xlabel(xlabel)


def _peak(time: np.ndarray, values: np.ndarray) -> tuple[float, float] | None:
    """(value, time) of the largest |value|, ignoring NaN; None if there is none."""
    finite = np.isfinite(values)
    if not finite.any():
        return None
    k = int(np.argmax(np.where(finite, np.abs(values), -np.inf)))
    return float(values[k]), float(time[k])


# --- the plots ---------------------------------------------------------------------


def _force_figure(run: _Run, body: str) -> Figure:
    """Fluid force (kN/m in 2D, kN in 3D) and moment (kN m/m, kN m) on `body` against time."""
    n = run.time.size
    force = _columns(run.series(f"bodies/{body}/force"), n) / 1e3
    moment = _columns(run.series(f"bodies/{body}/moment"), n) / 1e3
    per = "/m" if run.dim == 2 else ""
    held = _held_bearing(run, body, force * 1e3)
    fig = Figure(figsize=(11, 9.0 if held else 6.5))
    axes = fig.subplots(3 if held else 2, 1, sharex=True)
    top, bottom = axes[0], axes[1]
    _lines(top, run.time, force, _shown_components(run.dim, False), "F")
    finite = np.isfinite(force[:, 0])
    t_mean, f_mean = centred_running_mean(run.time[finite], force[finite, 0])
    released = _release_time(run, body)
    if t_mean.size:
        # A window across the release mixes the force the bearings held with the free
        # girder's: the line breaks there, and its held part is what the title's mean reads.
        shown = f_mean
        if released is not None:
            shown = np.where(np.abs(t_mean - released) < 0.5 * DESIGN_WINDOW, np.nan, f_mean)
        top.plot(t_mean, shown, color="k", lw=1.6, label=f"F_x, {DESIGN_WINDOW:g} s mean")
    if held:
        _bearing_lines(top, run, held, force * 1e3)
    top.set_ylabel(f"force (kN{per})")
    _lines(bottom, run.time, moment, _shown_components(run.dim, True), "M")
    bottom.set_ylabel(("moment about y" if run.dim == 2 else "moment") + f" at the centre (kN m{per})")
    if held:
        _reaction_lines(axes[2], run, body, held)
        axes[2].set_ylabel(f"bearing reactions (kN{per})")
    _mark_release(list(axes), released)
    # as the body's figures (engine/body_figures.py): up to the release, the load it stood
    stood = run.time <= released if released is not None else np.ones(n, dtype=bool)
    peak = _peak(run.time[stood], force[stood, 0])
    peak_text = "no data" if peak is None else f"{peak[0]:.4g} kN{per} at t = {peak[1]:.3g} s"
    if released is not None:
        peak_text += " while held"
    held_mean = f_mean[t_mean + 0.5 * DESIGN_WINDOW <= released] if released is not None else f_mean
    if held_mean.size:
        peak_text += f"; {DESIGN_WINDOW:g} s mean {held_mean.max():.4g} kN{per}"
    top.set_title(f"{body}: fluid force and moment\n(peak streamwise force {peak_text})", fontsize=10)
    _finish(list(axes), beside=True)
    fig.tight_layout()
    return fig


@dataclass(frozen=True)
class _HeldBearing:
    """A body on bearings while they held, as its figures read it (engine/body_figures.py):
    its bearing's fields (the stored scene's), its mass and its shape's (kg or kg/m; None if
    unknown), its weight (N or N/m), its centre's height above the seat (m), how many rows
    show it where it stood (rows_stood) and the force the bearings answered to on those rows
    (settled_bearing_force, N or N/m)."""

    bearing: dict
    mass: float
    shape_mass: float | None
    weight: float
    lever: float
    rows: int
    settled: np.ndarray


def _held_bearing(run: _Run, body: str, force: np.ndarray) -> _HeldBearing | None:
    """A body held by bearings for at least two rows of its `force` history (N or N/m), or
    None."""
    spec = next((b for b in run.scene.get("bodies", []) if b["name"] == body), None)
    measures = dict(run.root.attrs.get("bodies", {})).get(body, {})
    if (
        spec is None
        or spec.get("motion") != "bearing"
        or not spec.get("bearing")
        or measures.get("mass") is None
    ):
        return None
    released = run.series(f"bodies/{body}/released")
    gave_way = np.flatnonzero(released > 0.5) if released is not None else np.empty(0, int)
    rows = rows_stood(gave_way, run.time.size)
    if rows < 2:
        return None
    bearing, mass = spec["bearing"], measures["mass"]
    return _HeldBearing(
        bearing=bearing,
        mass=mass,
        shape_mass=measures.get("shape_mass"),
        weight=mass * scene_gravity(run.scene),
        lever=bearing_lever(measures),
        rows=rows,
        settled=settled_bearing_force(run.time[:rows], force[:rows], bearing),
    )


def _bearing_lines(ax, run: _Run, held: _HeldBearing, force: np.ndarray) -> None:
    """While the bearings hold: the horizontal force they answer to (its trailing mean over
    their release_window) and their sliding capacity mu max(W - F_z, 0) + S from the same
    mean (kN/m in 2D, kN in 3D), as the body's figures read them (engine/body_figures.py).
    `force`: the whole force history (N or N/m), for the scale."""
    bearing, settled, time = held.bearing, held.settled, run.time[: held.rows]
    capacity = sliding_capacity(held.weight, settled[:, 2], bearing["friction"], bearing["shear_capacity"])
    labels = COMPONENT_LABELS if run.dim == 3 else ("x", "z")
    label = f"|F_h|, last {bearing.get('release_window', 0.0):g} s mean"
    ax.plot(time, horizontal_force(settled, labels) / 1e3, color="tab:red", lw=1.2, label=label)
    ax.plot(time, capacity / 1e3, color="tab:red", ls="--", lw=1.2, label="bearing capacity")
    capacity_line = ax.lines[-1]
    # The run's capacity is that of its particles' weight; where that is more than 5% off the
    # shape's (the estimate's warning), the shape's capacity on the same force is drawn too.
    if weighs_off_its_shape(held.mass, held.shape_mass):
        shape_capacity = sliding_capacity(
            held.shape_mass * scene_gravity(run.scene),
            settled[:, 2],
            bearing["friction"],
            bearing["shear_capacity"],
        )
        label = f"capacity with the shape's weight (the run's is {held.mass / held.shape_mass:.2f} times it)"
        ax.plot(time, shape_capacity / 1e3, color="tab:red", ls=":", lw=1.2, label=label)
        capacity = np.minimum(capacity, shape_capacity)
    # A capacity far above every force (a shear key) would flatten the forces onto the axis.
    largest = np.nanmax(np.abs(force[:, [0, 2]])) / 1e3 if np.isfinite(force[:, [0, 2]]).any() else 0.0
    if largest > 0 and np.min(capacity) / 1e3 > OFF_SCALE * largest:
        ax.set_ylim(-1.2 * largest, 1.2 * largest)
        per = "/m" if run.dim == 2 else ""
        for line in ax.lines[ax.lines.index(capacity_line) :]:
            line.set_label(
                f"{line.get_label()}: at least {np.min(capacity) / 1e3:.3g} kN{per}, off the scale"
            )


# A bearing capacity this many times the largest force is drawn off the scale of the forces.
OFF_SCALE = 4.0


def _reaction_lines(ax, run: _Run, body: str, held: _HeldBearing) -> None:
    """While the bearings hold: the vertical reaction of each line of them under the settled
    force and moment (engine.effects.bodies.line_reactions; kN/m in 2D, kN in 3D), or of each
    of two lines sharing the net load where the bearing has no spacing, and the pull at which
    a line lifts, minus half the uplift capacity."""
    bearing, settled, time = held.bearing, held.settled, run.time[: held.rows]
    spacing = bearing.get("spacing")
    if spacing is None:
        ax.plot(
            time, 0.5 * (held.weight - settled[:, 2]) / 1e3, color="tab:blue", label="each line, (W - F_z)/2"
        )
    else:
        pitch = settled_bearing_pitch(run.root, f"bodies/{body}", time, bearing)
        upstream, downstream = line_reactions(
            held.weight, settled[:, 0], settled[:, 2], pitch, held.lever, spacing
        )
        ax.plot(time, upstream / 1e3, color="tab:blue", label=f"upstream line (x_c - {spacing / 2:g} m)")
        ax.plot(
            time, downstream / 1e3, color="tab:orange", label=f"downstream line (x_c + {spacing / 2:g} m)"
        )
    ax.axhline(
        -0.5 * bearing.get("uplift_capacity", 0.0) / 1e3, color="k", ls=":", lw=1.0, label="a line lifts"
    )


def _motion_figure(run: _Run, body: str) -> Figure:
    """Displacement (m) and rotation (degrees) of `body` against time."""
    n = run.time.size
    displacement = _columns(run.series(f"bodies/{body}/displacement"), n)
    rotation = np.degrees(_columns(run.series(f"bodies/{body}/rotation"), n))
    fig = Figure(figsize=(8, 6.5))
    top, bottom = fig.subplots(2, 1, sharex=True)
    _lines(top, run.time, displacement, _shown_components(run.dim, False), "d")
    top.set_ylabel("displacement (m)")
    _lines(bottom, run.time, rotation, _shown_components(run.dim, True), r"\theta")
    bottom.set_ylabel(("rotation about y" if run.dim == 2 else "rotation") + " (degrees)")
    released = _release_time(run, body)
    _mark_release([top, bottom], released)
    if released is not None:
        after = run.time >= released
        dx = run.scene.get("numerics", {}).get("dx", 0.0)
        fell = unseated_time(run.time[after], -displacement[after, COMPONENT_LABELS.index("z")], dx)
        if fell is not None:
            for k, ax in enumerate([top, bottom]):
                label = f"fell off its seat, t = {fell:.3g} s" if k == 0 else None
                ax.axvline(fell, color="tab:red", ls=":", lw=1.2, label=label)
    top.set_title(f"{body}: displacement and rotation")
    _finish([top, bottom])
    fig.tight_layout()
    return fig


def _diagnostics_panel(ax, run: _Run, key: str, label: str, log: bool) -> None:
    """One diagnostics history against time; log y if asked and some values are > 0."""
    path = f"diagnostics/{key}"
    companion, own_label, companion_label = DIAGNOSTIC_COMPANIONS.get(key, (None, None, None))
    shown = [(_diagnostic(run, key), own_label)]
    if companion is not None:
        values = _diagnostic(run, companion)
        if np.isfinite(values).any():  # a store from before the companion was recorded has none
            shown.append((values, companion_label))
    everything = np.concatenate([values for values, _ in shown])
    positive = everything[np.isfinite(everything) & (everything > 0)]
    use_log = log and positive.size > 0
    if use_log:
        ax.set_yscale("log")
    for values, series_label in shown:
        if use_log:
            values = np.where(np.isfinite(values) & (values > 0), values, np.nan)
        label_of_line = series_label if len(shown) > 1 else None
        ax.plot(
            run.time, values, marker="o" if run.time.size < 3 else None, ms=4, lw=1.0, label=label_of_line
        )
    if len(shown) > 1:
        ax.legend(loc="best", fontsize=8)
        if use_log:  # the bulk's first rows, still at rest (1e-16), would take the axis's decades
            ax.set_ylim(bottom=0.5 * max(float(positive.min()), 1e-6 * float(positive.max())))
    units = units_for(run.units(path), run.dim)
    ax.set_ylabel(f"{label} ({units})" if units else label)
    ax.grid(True, alpha=0.4)


def _diagnostic(run: _Run, key: str) -> np.ndarray:
    """diagnostics/<key> over the run's rows, NaN where it is missing or of another length."""
    values = run.series(f"diagnostics/{key}")
    if values is None or values.shape != run.time.shape:
        return np.full(run.time.shape, np.nan)
    return values


# The scene's stations: {scene key: (history, axis label, factor from its SI unit)}.
STATION_PLOTS = {
    "gauges": ("gauges/level", "water level (m)", 1.0),
    "probes": ("probes/pressure", "pressure (kPa)", 1e-3),
}


def _stations_figure(run: _Run, key: str) -> Figure:
    """The scene's gauges' water levels (m) or its probes' pressures (kPa) against time, one
    line per station named as in the scene, with the bearings' release marked."""
    path, label, factor = STATION_PLOTS[key]
    names = [station["name"] for station in run.scene[key]]
    values = _columns(run.series(path), run.time.size) * factor
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    for column, name in enumerate(names[: values.shape[1]]):
        ax.plot(run.time, values[:, column], lw=1.2, label=name)
    ax.set_ylabel(label)
    releases = [t for t in (_release_time(run, body) for body in _body_names(run)) if t is not None]
    _mark_release([ax], min(releases) if releases else None)
    kind = "water level at the gauges" if key == "gauges" else "pressure at the probes"
    ax.set_title(f"{run.scene.get('name', run.directory.name)}: {kind}")
    _finish([ax], lone=bool(names))
    fig.tight_layout()
    return fig


def _diagnostics_figure(run: _Run) -> Figure:
    """A grid of the run's diagnostics against time, units from the store's attributes."""
    fig = Figure(figsize=(11, 6.5))
    axes = fig.subplots(2, 3, sharex=True).ravel()
    for ax, (key, label, log) in zip(axes, DIAGNOSTIC_PANELS):
        _diagnostics_panel(ax, run, key, label, log)
    for ax in axes[3:]:
        ax.set_xlabel("time (s)")
    status = run.root.attrs.get("status", "unknown")
    name = run.scene.get("name", run.directory.name)
    fig.suptitle(f"{name}: diagnostics ({run.time.size} rows, status {status})")
    fig.tight_layout()
    return fig


def _last_snapshot(path: Path) -> dict:
    """The last snapshot's arrays (position m, pressure Pa, kind) and its time (s)."""
    with h5py.File(path, "r") as f:
        name = sorted(k for k in f if k.startswith("snapshot_"))[-1]
        group = f[name]
        data = {key: np.asarray(group[key]) for key in ("position", "pressure", "kind")}
        data["time"] = float(group.attrs.get("time", np.nan))
        data["step"] = int(group.attrs.get("step", -1))
    return data


def _mid_plane_slice(run: _Run, position: np.ndarray) -> tuple[np.ndarray, str]:
    """In 3D, the particles within one spacing of the domain's mid-plane in y.

    Returns (mask, description); in 2D every particle. If the slice is empty (no
    spacing or domain in the scene), every particle, projected."""
    every = np.ones(position.shape[0], dtype=bool)
    if run.dim != 3:
        return every, "x-z section"
    dx = run.scene.get("numerics", {}).get("dx")
    domain = run.scene.get("domain", {})
    lo, hi = domain.get("lo", []), domain.get("hi", [])
    if dx and len(lo) == 3 and len(hi) == 3:
        y_mid = 0.5 * (lo[1] + hi[1])
        mask = np.abs(position[:, 1] - y_mid) <= dx
        if mask.any():
            return mask, f"|y - {y_mid:.3g} m| <= {dx:.3g} m"
    return every, "all particles projected on x-z"


def _marker_size(fig: Figure, x: np.ndarray, z: np.ndarray, dx: float | None) -> float:
    """Scatter marker area (points^2) so that a particle is about one spacing wide."""
    if not dx or x.size == 0:
        return 4.0
    width_in, height_in = fig.get_size_inches()
    span_x = max(float(np.ptp(x)), dx)
    span_z = max(float(np.ptp(z)), dx)
    points_per_metre = min(0.75 * width_in * 72 / span_x, 0.7 * height_in * 72 / span_z)
    return float(np.clip((0.9 * dx * points_per_metre) ** 2, 0.3, 400.0))


def _colour_limits(values: np.ndarray) -> tuple[float | None, float | None]:
    """Colour scale limits: the 0.5 and 99.5 percentiles of the finite values, so that a
    few outlying particles do not wash out the rest (None, None if there are none)."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return None, None
    lo, hi = np.percentile(finite, [0.5, 99.5])
    return (float(lo), float(hi)) if hi > lo else (float(finite.min()), float(finite.max()))


def _extend(values: np.ndarray, limits: tuple[float | None, float | None]) -> str:
    """The colourbar's `extend`: the ends at which some values lie beyond the limits."""
    lo, hi = limits
    if lo is None or not np.isfinite(values).any():
        return "neither"
    below, above = np.nanmin(values) < lo, np.nanmax(values) > hi
    return {(True, True): "both", (True, False): "min", (False, True): "max"}.get((below, above), "neither")


def _snapshot_figure(run: _Run, path: Path) -> Figure:
    """The last snapshot in the x-z view: fluid by pressure (kPa), walls grey, bodies black.

    In 3D only the particles within one spacing of the mid-plane in y are drawn."""
    snap = _last_snapshot(path)
    position, kind = snap["position"], snap["kind"]
    mask, where = _mid_plane_slice(run, position)
    x, z = position[mask, 0], position[mask, 2]
    kind, pressure_kpa = kind[mask], snap["pressure"][mask] / 1e3
    aspect = (np.ptp(z) / np.ptp(x)) if x.size and np.ptp(x) > 0 else 1.0
    fig = Figure(figsize=(10, float(np.clip(7.5 * aspect + 1.3, 3.0, 9.0))))
    ax = fig.subplots()
    size = _marker_size(fig, x, z, run.scene.get("numerics", {}).get("dx"))
    for code, colour, label in ((WALL, "0.6", "wall"), (BODY, "k", "body")):
        sel = kind == code
        if sel.any():
            ax.scatter(x[sel], z[sel], s=size, c=colour, marker="s", lw=0, label=label)
    fluid = kind == FLUID
    limits = _colour_limits(pressure_kpa[fluid])
    sc = ax.scatter(
        x[fluid], z[fluid], s=size, c=pressure_kpa[fluid], cmap="viridis",
        vmin=limits[0], vmax=limits[1], lw=0, label="fluid",
    )  # fmt: skip
    # A colourbar in an inset keeps the height of the (equal-aspect) axes.
    fig.colorbar(
        sc, cax=ax.inset_axes([1.015, 0.0, 0.02, 1.0]), label="pressure (kPa)",
        extend=_extend(pressure_kpa[fluid], limits),
    )  # fmt: skip
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"snapshot at t = {snap['time']:.4g} s (step {snap['step']}, {where})")
    ax.grid(True, alpha=0.4)
    ax.legend(loc="upper right", fontsize=8, markerscale=max(1.0, 6.0 / np.sqrt(size)))
    fig.tight_layout()
    return fig
