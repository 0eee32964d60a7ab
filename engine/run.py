"""The one time loop: run(scene, out=DIR, progress=...) -> RunSummary."""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from . import checkpoint
from .advice import body_measures
from .checkpoint import Checkpoint, LoopPosition
from .diagnostics import DIAGNOSTIC_UNITS, Recorder
from .effects import build_effects
from .effects.bodies import init_bodies
from .errors import ResumeError, RunDirectoryError, RunStopped, SimulationError
from .estimate import counts_over_the_run
from .geometry import FLUID, WALL, build_particles, lattice
from .kernels import Kernel
from .memory import peak_resident_bytes
from .results import ResultsWriter, Series, open_store
from .rigid import moment_to_xyz, rotation_vector, to_xyz
from .run_directory import RESULTS_NAME, SNAPSHOTS_DIR, clear_run, run_entries
from .scene import Scene, SceneError, load_scene, shape_bounds
from .snapshots import SnapshotWriter
from .state import ParticleState, initial_state
from .step import Stepper
from .workers import checked_threads, settle_malloc_thresholds


@dataclass
class RunSummary:
    status: str  # "complete", "failed" or "stopped" (a progress callback raised RunStopped)
    error: str | None
    steps: int
    t: float
    wall_seconds: float
    stage_seconds: dict[str, float]
    threads: int  # the pair search's and the pair sums' threads (run's `threads`)
    n_particles: int
    n_fluid: int
    n_wall: int
    out: Path | None
    release_times: dict[str, float | None] = field(default_factory=dict)
    # each body's figures (engine.body_figures.body_figures) and the run's quality figures
    # (engine.run_quality.run_quality), as in `isph run`'s report and a job's summary
    bodies: dict[str, dict] = field(default_factory=dict)
    quality: dict = field(default_factory=dict)
    history: dict[str, np.ndarray] = field(default_factory=dict)
    state: ParticleState | None = None
    resumed_from: float | None = None  # the checkpoint's time, for a resumed run
    # the process's peak resident memory at the run's end (VmHWM, bytes): the run's own in
    # `isph run` and in a service job, each a process of its own; in a process that did
    # more before (several runs from one script, a resumed run's later process), that
    # process's
    peak_memory_bytes: int | None = None

    @property
    def particle_steps_per_second(self) -> float:
        return self.n_particles * self.steps / self.wall_seconds if self.wall_seconds > 0 else 0.0

    def as_dict(self) -> dict:
        return {
            "status": self.status,
            "error": self.error,
            "steps": self.steps,
            "t": self.t,
            "wall_seconds": round(self.wall_seconds, 3),
            "stage_seconds": {k: round(v, 3) for k, v in self.stage_seconds.items()},
            "threads": self.threads,
            "n_particles": self.n_particles,
            "n_fluid": self.n_fluid,
            "n_wall": self.n_wall,
            "release_times": self.release_times,
            "bodies": self.bodies,
            "quality": self.quality,
            "particle_steps_per_second": round(self.particle_steps_per_second, 1),
            "peak_memory_bytes": self.peak_memory_bytes,
            "out": str(self.out) if self.out else None,
            "resumed_from": self.resumed_from,
        }


class _MemoryWriter:
    """Collects history rows in memory when a run has no output directory."""

    def __init__(self, series: list[Series], scene_json: str, dimension: int) -> None:
        self.rows: dict[str, list] = {"time": []} | {s.path: [] for s in series}
        self.attrs: dict = {"scene": scene_json, "dimension": dimension}

    def append(self, row: dict) -> None:
        for path in self.rows:
            self.rows[path].append(np.asarray(row[path], dtype=float))

    def set_attrs(self, **attrs) -> None:
        self.attrs.update(attrs)

    def close(self, status: str, error: str | None = None, **attrs) -> None:
        pass

    def history(self) -> dict[str, np.ndarray]:
        return {k: np.array(v) for k, v in self.rows.items()}

    def as_group(self):
        """The rows as an in-memory zarr group laid out as a results store, for the readers
        of one (engine.body_figures, engine.run_quality)."""
        import zarr

        root = zarr.open_group(store=zarr.storage.MemoryStore(), mode="w", zarr_format=3)
        root.update_attributes(self.attrs)
        for path, values in self.history().items():
            root.create_array(path, data=values)
        return root


def _summary_figures(scene: Scene, root) -> tuple[dict, dict]:
    """Each body's figures (engine.body_figures) and the run's quality figures
    (engine.run_quality) from a results store's group, or empty where it holds no row."""
    from .body_figures import body_figures
    from .run_quality import run_quality

    if root["time"].shape[0] == 0:
        return {}, {}
    return (body_figures(root) if scene.bodies else {}), run_quality(root)


def lattice_kernel_sum(scene: Scene) -> float:
    """Kernel sum sigma of a particle with full support on the initial lattice: the
    reference against which density ratios and free-surface flags are measured."""
    num = scene.numerics
    kernel = Kernel(num.kernel, scene.dim, num.h_factor * num.dx)
    reach = int(np.ceil(kernel.support / num.dx)) + 1
    lo = -np.full(scene.dim, (reach + 0.5) * num.dx)
    pts = lattice(lo, -lo, num.dx)
    r = np.linalg.norm(pts, axis=1)
    return float(num.dx**scene.dim * kernel.w(r).sum())


BODY_SERIES = {
    "displacement": "m",
    "rotation": "rad",
    "velocity": "m/s",
    "force": "N/m in 2D, N in 3D",
    "force_surface": "N/m in 2D, N in 3D",
    "moment": "N m/m in 2D, N m in 3D",
}


def _body_row(state: ParticleState) -> dict:
    row = {}
    dim = state.dim
    for body in state.bodies:
        base = f"bodies/{body.name}"
        row[f"{base}/displacement"] = to_xyz(body.centre - body.centre0, dim)
        row[f"{base}/rotation"] = rotation_vector(body.orientation)
        row[f"{base}/velocity"] = to_xyz(body.velocity, dim)
        row[f"{base}/force"] = to_xyz(body.force, dim)
        row[f"{base}/force_surface"] = to_xyz(body.force_surface, dim)
        row[f"{base}/moment"] = moment_to_xyz(body.moment, dim)
        row[f"{base}/released"] = 1.0 if body.released else 0.0
    return row


def _history_series(scene: Scene) -> list[Series]:
    series = [Series(f"diagnostics/{k}", (), (), u) for k, u in DIAGNOSTIC_UNITS.items()]
    for body in scene.bodies:
        for name, units in BODY_SERIES.items():
            series.append(Series(f"bodies/{body.name}/{name}", (3,), ("component",), units))
        series.append(Series(f"bodies/{body.name}/released", (), (), "1"))
    series.append(Series("gauges/level", (len(scene.gauges),), ("gauge",), "m"))
    series.append(Series("probes/pressure", (len(scene.probes),), ("probe",), "Pa"))
    return series


def _coordinates(scene: Scene) -> dict:
    return {
        "gauges/gauge": (
            np.arange(len(scene.gauges)),
            {
                "units": "1",
                "names": [g.name for g in scene.gauges],
                "positions": [g.x for g in scene.gauges],
            },
        ),
        "probes/probe": (
            np.arange(len(scene.probes)),
            {
                "units": "1",
                "names": [p.name for p in scene.probes],
                "positions": [p.x for p in scene.probes],
            },
        ),
    }


def _refuse_without_output(scene: Scene, out_dir: Path | None) -> None:
    for name in ("snapshot_interval", "checkpoint_interval"):
        if getattr(scene.output, name) is not None and out_dir is None:
            raise SceneError(f"output.{name}: snapshots and checkpoints need an output directory (out=...)")


ProgressCallback = Callable[[dict], None]


@dataclass
class _Outputs:
    """Where a run writes, and when: histories, snapshots, checkpoints."""

    writer: ResultsWriter | _MemoryWriter
    snapshots: SnapshotWriter | None
    out_dir: Path | None
    scene_json: str
    loop: LoopPosition


def _due(t: float, at: float | None) -> bool:
    return at is not None and t >= at - 1e-12


def _advance(at: float, interval: float, t: float) -> float:
    """The first of at, at + interval, at + 2 interval, ... after t (s). Far behind (an
    interval much shorter than the step, such as 1e-308 s) it jumps most of the way at
    once, and an interval below the float spacing at t gives the next float after t: added
    one at a time, a 1e-308 s interval never moved `at`, and the run hung in this loop."""
    behind = (t + 1e-12 - at) / interval
    if behind > 1000.0:
        at += math.floor(behind - 1.0) * interval if math.isfinite(behind) else t + 1e-12 - at
    while at <= t + 1e-12:
        after = at + interval
        if after == at:
            return math.nextafter(t + 1e-12, math.inf)
        at = after
    return at


def _body_attributes(scene: Scene, state: ParticleState) -> dict:
    """Root attribute `bodies`: each body's mass as the run has it (its particles') beside
    its shape's, and the area (2D) or volume (3D) of both (engine/advice.py), and its
    centre of mass at t = 0 (x, y, z; y = 0 in 2D): its `moment` is about that centre as the
    body carries it (`centre` + `displacement`), so a moment about a bearing or a pier's
    top is found from it; and the z of its underside (`seat`), where bearings seat it."""
    mass_units, measure_units = ("kg/m", "m^2") if scene.dim == 2 else ("kg", "m^3")
    centres = {body.name: to_xyz(body.centre0, scene.dim).tolist() for body in state.bodies}
    seats = {body.name: shape_bounds(body.shape, scene.dim)[0][-1] for body in scene.bodies}
    return {
        name: {
            "mass": mass,
            "shape_mass": mass * exact / covered if covered > 0 else None,
            "particle_measure": covered,
            "shape_measure": exact,
            "centre": centres[name],
            "seat": seats[name],
            "units": {"mass": mass_units, "measure": measure_units, "centre": "m", "seat": "m"},
        }
        for name, covered, exact, mass in body_measures(scene, state)
    }


def _start(scene: Scene):
    particles = build_particles(scene)
    body_density = np.array([b.density for b in scene.bodies], dtype=float)
    state = initial_state(particles, scene.numerics.dx, scene.fluid.rho0, body_density)
    state.sigma_ref = lattice_kernel_sum(scene)
    init_bodies(scene, state)
    return state


def _open_outputs(scene: Scene, out_dir: Path | None, flush_seconds: float, saved: Checkpoint | None):
    series = _history_series(scene)
    scene_json = scene.model_dump_json()
    output = scene.output
    if saved is not None:
        loop = saved.loop
        writer = ResultsWriter.reopen(out_dir / RESULTS_NAME, series, loop.history_rows, flush_seconds)
    else:
        loop = LoopPosition(
            next_record=output.history_interval or 0.0,
            next_snapshot=0.0 if output.snapshot_interval else None,
            next_checkpoint=output.checkpoint_interval,
            history_rows=0,
            snapshots=0,
            wall_seconds=0.0,
        )
        if out_dir is not None:
            clear_run(out_dir)  # a fresh run keeps nothing of an earlier one (run_directory)
            writer = ResultsWriter(
                out_dir / RESULTS_NAME,
                scene_json,
                scene.dim,
                series,
                _coordinates(scene),
                flush_seconds=flush_seconds,
            )
        else:
            writer = _MemoryWriter(series, scene_json, scene.dim)
    snapshots = None
    if output.snapshot_interval is not None:
        keep = loop.snapshots if saved is not None else None
        snapshots = SnapshotWriter(out_dir / SNAPSHOTS_DIR, keep=keep)
    return _Outputs(writer, snapshots, out_dir, scene_json, loop)


def _wall_due(last: float, every: float | None) -> bool:
    """Whether `every` seconds of wall time have passed since `last` (perf_counter)."""
    return every is not None and time.perf_counter() - last >= every


def run(
    scene: Scene | dict,
    out: str | Path | None = None,
    progress: ProgressCallback | None = None,
    max_steps: int | None = None,
    flush_seconds: float = 5.0,
    resume: bool = False,
    threads: int | Callable[[], int] | None = None,
    overwrite: bool = False,
    checkpoint_wall_seconds: float | None = None,
) -> RunSummary:
    """Run a scene to its t_end (or `max_steps`).

    With `out`, histories go to `out/results.zarr` as the run goes; without it they
    are returned in `RunSummary.history`. Invalid scenes raise SceneError before any
    work; a run that cannot go on ends with status "failed" and its error, keeping
    every history row written so far. `progress` is called after every step with
    t, t_end, step, wall_seconds and the state (to read, not change); it may raise
    RunStopped to end the run cleanly (status "stopped"; the store says "failed" with
    the reason). Buffered history rows
    reach the store at least every `flush_seconds` of wall time.

    With `output.snapshot_interval`, particle snapshots go to `out/snapshots/` (HDF5 and
    XDMF); with `output.checkpoint_interval`, the full state goes to `out/checkpoint.h5`
    at that interval and at a clean stop, and also, with `checkpoint_wall_seconds`, once
    that much wall time has passed since the last one (a service job's interval comes from
    its estimate, which a busy machine can make several times too short a promise of work
    kept; a checkpoint changes no history). `resume=True` continues from that checkpoint,
    so that the histories have no missing and no duplicated rows (ResumeError if it
    cannot: no checkpoint, another scene, another engine layout, a damaged file). A fresh
    run into an `out` that holds an earlier run's results.zarr, checkpoint, snapshots or
    plots raises RunDirectoryError before any work, unless `overwrite=True`, which removes
    them first (engine/run_directory.py; `isph run --overwrite`).

    `threads` (default: two where the process may use two cores, else one) is how many
    threads the pair search and the sums over the pairs use; they split only large
    scenes (about 50k particles and up, engine/workers.py). Where several runs share the
    cores, give each its share (the service and `isph sweep` do). A function of no
    arguments instead is asked for the count before every step (a service job's share as
    other jobs start and end; it must be cheap); RunSummary.threads is then the last count.
    The histories do not depend on it beyond rounding.
    """
    thread_source = threads if callable(threads) else None
    threads = checked_threads(thread_source() if thread_source is not None else threads)
    settle_malloc_thresholds(os.environ)  # what the step's arrays cost must not depend on history
    # The step's BLAS calls (norms and dot products of the pressure solve) are on vectors
    # too short to gain from threads, and on a busy machine OpenBLAS's waiting threads
    # made each of them several hundred times slower (docs/performance.md).
    with threadpool_limits(limits=1, user_api="blas"):
        return _run(
            scene,
            out,
            progress,
            max_steps,
            flush_seconds,
            resume,
            threads,
            thread_source,
            overwrite,
            checkpoint_wall_seconds,
        )


def _close(writer, status: str, error: str | None, state, stepper: Stepper, start: float):
    """End the run's store (its rows flushed, status and the run's root attributes set)
    and its threads; (wall seconds, threads, stage seconds, peak memory)."""
    wall = time.perf_counter() - start
    threads = stepper.workers.threads  # the last count, where a thread source changed it
    stepper.workers.close()
    stage_seconds = dict(stepper.stage_seconds)
    peak_memory = peak_resident_bytes()
    writer.close(
        status,
        error,
        stage_seconds=stage_seconds,
        wall_seconds=wall,
        peak_memory_bytes=peak_memory,
        steps=state.step,
        n_particles=state.n,
        threads=threads,
        release_times={b.name: b.release_time for b in state.bodies if b.mode == "bearing"},
    )
    return wall, threads, stage_seconds, peak_memory


def _run(
    scene: Scene | dict,
    out: str | Path | None,
    progress: ProgressCallback | None,
    max_steps: int | None,
    flush_seconds: float,
    resume: bool,
    threads: int,
    thread_source: Callable[[], int] | None,
    overwrite: bool = False,
    checkpoint_wall_seconds: float | None = None,
) -> RunSummary:
    # A Scene is checked again: frozen models are edited with model_copy(update=...),
    # which pydantic does not validate (a t_end of -1 ran as a run of no steps).
    scene = load_scene(scene.model_dump() if isinstance(scene, Scene) else scene)
    out_dir = Path(out) if out is not None else None
    if resume and out_dir is None:
        raise ResumeError("resume: give the output directory of the run to resume (out=...)")
    found = run_entries(out_dir) if out_dir is not None and not resume and not overwrite else []
    if found:
        raise RunDirectoryError(
            f"out: {out_dir} already holds a run ({', '.join(found)}); pass overwrite=True to replace "
            "it, resume=True to go on with it, or another directory"
        )
    _refuse_without_output(scene, out_dir)
    saved = None
    if resume:
        saved = checkpoint.load(out_dir, scene.model_dump_json())
        state = saved.state
    else:
        state = _start(scene)
    resumed_from = state.t if saved is not None else None
    stepper = Stepper(scene, build_effects(scene), threads)
    if saved is None:  # refuses particles at t_end beyond the machine's memory, before the store
        counts_over_the_run(scene, state.n, stepper.effects)
    recorder = Recorder(scene, state)
    if saved is not None:
        stepper.restore(saved.stepper)
        recorder.restore(saved.recorder)
    outputs = _open_outputs(scene, out_dir, flush_seconds, saved)
    writer, loop = outputs.writer, outputs.loop
    if saved is None:  # {} for a scene without bodies, as README lists it
        writer.set_attrs(bodies=_body_attributes(scene, state))
    stepper.stage_seconds = dict(loop.stage_seconds)
    output = scene.output
    start = time.perf_counter() - loop.wall_seconds
    status, error = "complete", None
    last_dt = 0.0
    last_report: dict = {}

    def record() -> None:
        row = {"time": state.t, "gauges/level": recorder.levels(state)}
        row["probes/pressure"] = recorder.pressures(state)
        diag = recorder.diagnostics(state, last_report, last_dt, time.perf_counter() - start)
        row.update({f"diagnostics/{k}": v for k, v in diag.items()})
        row.update(_body_row(state))
        writer.append(row)

    last_checkpoint = time.perf_counter()

    def save_checkpoint() -> None:
        nonlocal last_checkpoint
        last_checkpoint = time.perf_counter()
        writer.flush()
        loop.history_rows = writer.rows_written
        loop.snapshots = outputs.snapshots.count if outputs.snapshots is not None else 0
        loop.wall_seconds = time.perf_counter() - start
        loop.stage_seconds = dict(stepper.stage_seconds)
        checkpoint.save(
            out_dir,
            Checkpoint(state, stepper.export(), recorder.export(), loop, outputs.scene_json),
        )

    if saved is None:
        record()
        if _due(state.t, loop.next_snapshot):
            outputs.snapshots.write(state)
            loop.next_snapshot = _advance(loop.next_snapshot, output.snapshot_interval, state.t)
    try:
        while state.t < scene.t_end * (1.0 - 1e-12):
            if max_steps is not None and state.step >= max_steps:
                break
            if thread_source is not None:
                stepper.workers.resize(thread_source())
            dt = stepper.choose_dt(state, scene.t_end)
            ctx = stepper.advance(state, dt)
            last_dt, last_report = ctx.dt, ctx.report
            # The step's pairs and fields (about 1 KB a particle in 2D) are not to be
            # held through the next step, as a loop variable would.
            del ctx
            done = state.t >= scene.t_end * (1.0 - 1e-12)
            if output.history_interval is None or _due(state.t, loop.next_record) or done:
                record()
                if output.history_interval is not None:
                    loop.next_record = _advance(loop.next_record, output.history_interval, state.t)
            if _due(state.t, loop.next_snapshot) or (done and outputs.snapshots is not None):
                outputs.snapshots.write(state)
                loop.next_snapshot = _advance(loop.next_snapshot, output.snapshot_interval, state.t)
            if _due(state.t, loop.next_checkpoint):
                loop.next_checkpoint = _advance(loop.next_checkpoint, output.checkpoint_interval, state.t)
                save_checkpoint()
            elif (
                _wall_due(last_checkpoint, checkpoint_wall_seconds) and output.checkpoint_interval is not None
            ):
                save_checkpoint()
            if progress is not None:
                progress(
                    {
                        "t": state.t,
                        "t_end": scene.t_end,
                        "step": state.step,
                        "wall_seconds": time.perf_counter() - start,
                        "state": state,  # read-only, for callers that check the run as it goes
                    }
                )
    except SimulationError as exc:
        status, error = "failed", str(exc)
    except RunStopped as exc:
        status, error = "stopped", f"{exc} (stopped at step {state.step}, t = {state.t:.6g} s)"
        if output.checkpoint_interval is not None:
            save_checkpoint()  # a clean stop: resume from exactly here
    except KeyboardInterrupt:
        # Ctrl-C may land inside a step, whose state is then half made: no checkpoint
        # from it (`isph run` turns SIGINT into RunStopped between steps instead).
        _close(writer, "failed", f"interrupted by the user at t = {state.t:.6g} s", state, stepper, start)
        raise
    except Exception as exc:  # a progress callback's own error, MemoryError, a fault in a library
        where = f"at step {state.step}, t = {state.t:.6g} s"
        _close(
            writer, "failed", f"the run stopped {where} on {type(exc).__name__}: {exc}", state, stepper, start
        )
        raise
    wall, threads, stage_seconds, peak_memory = _close(
        writer, "failed" if status == "stopped" else status, error, state, stepper, start
    )
    memory = isinstance(writer, _MemoryWriter)
    figures, quality = _summary_figures(scene, writer.as_group() if memory else open_store(out_dir))
    return RunSummary(
        status=status,
        error=error,
        steps=state.step,
        t=state.t,
        wall_seconds=wall,
        stage_seconds=stage_seconds,
        threads=threads,
        n_particles=state.n,
        n_fluid=int((state.kind == FLUID).sum()),
        n_wall=int((state.kind == WALL).sum()),
        out=out_dir,
        release_times={b.name: b.release_time for b in state.bodies if b.mode == "bearing"},
        bodies=figures,
        quality=quality,
        history=writer.history() if memory else {},
        state=state,
        resumed_from=resumed_from,
        peak_memory_bytes=peak_memory,
    )
