"""Parameter sweeps: the cases of a grid or a list, their names, and the summary table.

Shared by the HTTP service (POST /sweeps makes one job per case) and `isph sweep` (one
worker process per case on this machine, `run_local`); nothing here needs the web
framework. A case is one set of preset parameters: a point of a grid (the Cartesian
product of its values, the last parameter varying fastest) or an entry of a list, on
top of the parameters common to every case.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from engine.body_figures import FIGURE_UNITS, FIGURES, empty_figures

from . import results
from .sweep_convergence import convergence_studies, describe_studies, studies_csv

CONVERGENCE_NAME = "convergence.csv"  # a sweep over three or more dx: engine.convergence's study
# The summary's figures, per body, and their units.
UNITS = FIGURE_UNITS | {"sim_time": "s"}
_NAME_CHARACTERS = re.compile(r"[^A-Za-z0-9._=+-]")


@dataclass(frozen=True)
class Case:
    index: int
    name: str
    parameters: dict  # the case's own values, on top of the sweep's common parameters

    @property
    def label(self) -> str:
        """`dx=0.5, friction=0.3`, as errors and progress lines name the case."""
        return label(self.parameters)


def format_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "none"
    if isinstance(value, float):
        return f"{value:.12g}"
    return str(value)


def label(parameters: dict) -> str:
    return ", ".join(f"{k}={format_value(v)}" for k, v in parameters.items()) or "defaults"


def grid_size(grid: dict[str, list]) -> int:
    """The number of cases of a grid, without making them."""
    return math.prod(len(values) for values in grid.values())


def case_name(index: int, count: int, parameters: dict) -> str:
    """`case03-inflow_velocity=12-friction=0.3`: unique in its sweep (by the index), and
    usable as a folder name."""
    width = max(2, len(str(count - 1)))
    text = f"case{index:0{width}d}" + "".join(f"-{k}={format_value(v)}" for k, v in parameters.items())
    return _NAME_CHARACTERS.sub("_", text)[:120]


def expand(grid: dict[str, list] | None = None, cases: list[dict] | None = None) -> list[Case]:
    """The cases of a grid (every combination of its values) or of an explicit list."""
    if grid is not None:
        keys = list(grid)
        points = [dict(zip(keys, values)) for values in itertools.product(*(grid[k] for k in keys))]
    else:
        points = [dict(case) for case in cases or []]
    return [Case(i, case_name(i, len(points), p), p) for i, p in enumerate(points)]


def status_of(statuses: list[str]) -> str:
    """A sweep's status from its jobs': theirs if they all share one; else `running`
    while any is queued or running, then `failed` if any failed, `dismissed` if any
    was dismissed, `successful` otherwise."""
    present = set(statuses)
    if len(present) == 1:
        return present.pop()
    if present & {"accepted", "running"}:
        return "running"
    for status in ("failed", "dismissed"):
        if status in present:
            return status
    return "successful"


# --- the summary table -------------------------------------------------------------


def summary_row(
    case: Case,
    status: str,
    sim_time: float,
    scene: dict,
    peaks: dict | None,
    job_id: str | None = None,
) -> dict:
    """One row of the summary: the case, its job's state and, per body of its scene,
    the figures of `results.body_peaks` (None where there are no results yet)."""
    labels = ("x", "z") if scene.get("dim", 2) == 2 else ("x", "y", "z")
    bodies = []
    for body in scene.get("bodies", []):
        name = body["name"]
        found = (peaks or {}).get(name)
        figures = found or empty_figures(body.get("motion"), labels)
        bodies.append({"body": name} | figures)
    return {
        "case": case.index,
        "name": case.name,
        "job_id": job_id,
        "status": status,
        "sim_time": sim_time,
        "parameters": case.parameters,
        "bodies": bodies,
    }


def _parameter_keys(rows: list[dict]) -> list[str]:
    return list(dict.fromkeys(k for row in rows for k in row["parameters"]))


def _body_columns(rows: list[dict]) -> list[tuple[str, str, str | None]]:
    """(body, figure, component) of every body column, in the order of first appearance."""
    names = list(dict.fromkeys(b["body"] for row in rows for b in row["bodies"]))
    columns = []
    for name in names:
        mine = [b for row in rows for b in row["bodies"] if b["body"] == name]
        columns += [(name, figure, None) for figure in FIGURES]
        for vector in ("final_displacement", "final_rotation"):
            components = {c for b in mine for c in b.get(vector, {})}
            columns += [(name, vector, c) for c in ("x", "y", "z") if c in components]
    return columns


def columns(rows: list[dict]) -> list[str]:
    """The header of the CSV form: case, name, the cases' own parameters, status,
    sim_time, then per body <body>_<figure> for each of engine.body_figures.FIGURES, in
    its order, <body>_final_displacement_x (_y in 3D) and _z, and <body>_final_rotation_y
    (_x, _y and _z in 3D)."""
    body = ["_".join(p for p in column if p) for column in _body_columns(rows)]
    return ["case", "name", *_parameter_keys(rows), "status", "sim_time", *body]


def _cells(row: dict, rows: list[dict]) -> list:
    bodies = {b["body"]: b for b in row["bodies"]}
    cells = [row["case"], row["name"]]
    cells += [row["parameters"].get(k) for k in _parameter_keys(rows)]
    cells += [row["status"], row["sim_time"]]
    for name, figure, component in _body_columns(rows):
        value = bodies.get(name, {}).get(figure)
        cells.append(value.get(component) if isinstance(value, dict) else value)
    return cells


def _csv_cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return format_value(value)


def summary_csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns(rows))
    for row in rows:
        writer.writerow([_csv_cell(v) for v in _cells(row, rows)])
    return buffer.getvalue()


def summary_table(rows: list[dict]) -> str:
    """The summary as aligned text, for a terminal."""

    def show(value: object) -> str:
        if value is None:
            return "-"
        return f"{value:.4g}" if isinstance(value, float) else format_value(value)

    header = [c for c in columns(rows) if c != "name"]
    table = [header] + [[show(v) for i, v in enumerate(_cells(row, rows)) if i != 1] for row in rows]
    widths = [max(len(line[k]) for line in table) for k in range(len(header))]
    return "\n".join("  ".join(cell.rjust(w) for cell, w in zip(line, widths)) for line in table)


def read_peaks(job_dir: Path) -> dict | None:
    """`results.body_peaks` of a run's folder, or None if it has no results yet."""
    try:
        return results.body_peaks(job_dir)
    except results.ResultsNotFound:
        return None


# --- `isph sweep`: every case on this machine -----------------------------------------


def _run_case(scene: dict, out: str, name: str, report_seconds: float, threads: int) -> dict:
    """One case, in a worker process: the engine's run into `out` on `threads` threads,
    with a progress line on stderr every `report_seconds`."""
    from engine import load_scene, run

    last = time.monotonic()

    def progress(info: dict) -> None:
        nonlocal last
        now = time.monotonic()
        if now - last >= report_seconds:
            last = now
            percent = 100.0 * info["t"] / info["t_end"] if info["t_end"] > 0 else 0.0
            print(
                f"  {name}: t = {info['t']:.4g} of {info['t_end']:.4g} s ({percent:.0f}%), "
                f"step {info['step']}",
                file=sys.stderr,
                flush=True,
            )

    summary = run(load_scene(scene), out=out, progress=progress, threads=threads, overwrite=True)
    return {
        "status": "successful" if summary.status == "complete" else "failed",
        "t": summary.t,
        "steps": summary.steps,
        "wall_seconds": summary.wall_seconds,
        "error": summary.error,
    }


def left_out_note(names: list[str]) -> str:
    """What a case says of the common parameters it left out (presets.case_parameters: a
    3D span in a 2D case of a sweep over dim, a bearing's friction in a fixed-girder case)."""
    listed = ", ".join(names)
    verb = "shapes" if len(names) == 1 else "shape"
    return f"{listed} left out: {verb} nothing in this case's scene (given for the sweep's other cases)"


def unused_by_every_case(common: dict, left_out: list[list[str]]) -> str | None:
    """A common parameter left out of every case shapes nothing in the sweep: the refusal
    (field first) of the first such name, as a single run refuses it; None if there is none."""
    key = next((key for key in common if left_out and all(key in case for case in left_out)), None)
    if key is None:
        return None
    return (
        f"parameters.{key}: shapes nothing in any case of this sweep (each case leaves it out); leave it out"
    )


def build_cases(preset: str, grid: dict[str, list], parameters: dict) -> list[tuple[Case, object]]:
    """Every case of the grid and its scene; a case the engine refuses raises SceneError
    naming it, before anything runs."""
    from engine.presets import build_preset, case_parameters
    from engine.scene import SceneError

    built, left_out = [], []
    for case in expand(grid=grid):
        try:
            values, dropped = case_parameters(preset, parameters, case.parameters)
            built.append((case, build_preset(preset, **values)))
            left_out.append(dropped)
        except SceneError as exc:
            raise SceneError(f"case {case.index} ({case.label}): {exc}") from None
    unused = unused_by_every_case(parameters, left_out)
    if unused is not None:
        raise SceneError(unused)
    return built


def clear_sweep(out: Path) -> list[str]:
    """Remove an earlier local sweep from `out`: its cases' runs (engine.run_directory:
    their folders too once nothing else is in them), sweep.json and summary.csv. Returns
    the names removed; other files are left alone."""
    from engine.run_directory import clear_run

    removed = []
    plan = out / "sweep.json"
    names = [case["name"] for case in json.loads(plan.read_text()).get("cases", [])] if plan.exists() else []
    for name in names:
        folder = out / name
        if folder.is_dir() and not folder.is_symlink():
            clear_run(folder)
            if not any(folder.iterdir()):
                folder.rmdir()
            removed.append(name)
    for name in ("sweep.json", "summary.csv", CONVERGENCE_NAME):
        if (out / name).exists():
            (out / name).unlink()
            removed.append(name)
    return removed


def run_local(
    preset: str,
    grid: dict[str, list],
    parameters: dict,
    out: Path,
    workers: int,
    echo: Callable[[str], None] = lambda line: print(line, file=sys.stderr, flush=True),
    report_seconds: float = 5.0,
    threads: int | None = None,
) -> list[dict]:
    """Run every case of a grid, at most `workers` at once, each in its own process into
    out/<case name>/results.zarr; write out/sweep.json (the cases) and out/summary.csv, and
    for cases that differ in dx alone at three or more spacings, out/convergence.csv
    (service.sweep_convergence) with its lines echoed.
    Each case runs on `threads` threads (default: its share of the cores among the cases
    run at once, engine.workers.share_of_cores). Returns the summary rows, in case order."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from engine.estimate import estimate
    from engine.presets import case_parameters, typed_parameters
    from engine.scene import SceneError
    from engine.workers import checked_threads, share_of_cores

    built = build_cases(preset, grid, parameters)
    left_out = {case.index: case_parameters(preset, parameters, case.parameters)[1] for case, _ in built}
    at_once = min(len(built), max(1, workers))
    threads = share_of_cores(at_once) if threads is None else checked_threads(threads)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a place where nothing can be made, such as /proc
        raise SceneError(f"--out: cannot make {out} ({exc.strerror})") from None
    plan = {  # the values as the preset types them (a command line gives strings)
        "preset": preset,
        "parameters": typed_parameters(preset, parameters),
        "grid": {
            key: list(typed_parameters(preset, {key: v})[key] for v in values) for key, values in grid.items()
        },
        "cases": [
            {"case": c.index, "name": c.name, "parameters": typed_parameters(preset, c.parameters)}
            | ({"left_out": left_out[c.index]} if left_out[c.index] else {})
            for c, _ in built
        ],
    }
    (out / "sweep.json").write_text(json.dumps(plan, indent=2) + "\n")
    for case, scene in built:
        cost = estimate(scene)
        echo(f"{case.name}: {cost.describe()}")
        if left_out[case.index]:
            echo(f"{case.name}: {left_out_note(left_out[case.index])}")
        for warning in cost.warnings:
            echo(f"{case.name}: warning: {warning}")
    outcomes: dict[int, dict] = {}
    started = time.monotonic()
    pool = ProcessPoolExecutor(max_workers=max(1, workers), mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = {
            pool.submit(
                _run_case,
                scene.model_dump(mode="json"),
                str(out / case.name),
                case.name,
                report_seconds,
                threads,
            ): case
            for case, scene in built
        }
        echo(f"{len(built)} cases, {at_once} at once, {threads} thread(s) each")
        for future in as_completed(futures):
            case = futures[future]
            try:
                outcome = future.result()
            except Exception as exc:  # noqa: BLE001 - one broken case must not lose the others
                outcome = {"status": "failed", "t": 0.0, "steps": 0, "error": f"{type(exc).__name__}: {exc}"}
            outcomes[case.index] = outcome
            how = f"{outcome['steps']} steps to t = {outcome['t']:.4g} s"
            error = f" ({outcome['error']})" if outcome["status"] != "successful" and outcome["error"] else ""
            echo(
                f"[{len(outcomes)}/{len(built)}] {case.name}: {outcome['status']}, {how}{error}, "
                f"{time.monotonic() - started:.1f} s since the start"
            )
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    rows = [
        summary_row(
            case,
            outcomes[case.index]["status"],
            outcomes[case.index]["t"],
            scene.model_dump(mode="json"),
            read_peaks(out / case.name),
        )
        for case, scene in built
    ]
    (out / "summary.csv").write_text(summary_csv(rows))
    studies = convergence_studies(rows, [scene.numerics.dx for _, scene in built])
    if studies:
        (out / CONVERGENCE_NAME).write_text(studies_csv(studies))
        for line in describe_studies(studies):
            echo(line)
        echo(f"convergence: {out / CONVERGENCE_NAME}")
    return rows
