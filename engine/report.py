"""One self-contained HTML page of a run, to read or hand on: what was run, what it
was expected to cost against what it took, each body's figures and verdict, how far the
numerics held, what each stage cost, and every plot (embedded, so the page travels alone).

Read from the run's results store (also mid-run: the rows written so far); the plots are
drawn into the run's plots/ folder as `isph plot` draws them.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import uuid
from pathlib import Path

from . import __version__
from .body_figures import FIGURE_UNITS, body_figures, describe
from .estimate import estimate
from .plots import plot_run
from .results import open_store, stored_scene, written_time
from .run_directory import REPORT_NAME
from .run_quality import describe as describe_quality
from .run_quality import run_quality
from .scene import load_scene

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 62rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.2rem; margin-top: 2rem; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5rem 0; } td, th { padding: 0.2rem 0.7rem; text-align: left; }
th { background: #f2f2f2; } tr:nth-child(even) td { background: #fafafa; } td.num { text-align: right; }
.verdict { background: #f5f8ff; border-left: 4px solid #4a6fd1; padding: 0.5rem 0.8rem; }
.failed { background: #fff3f3; border-left: 4px solid #c33; padding: 0.5rem 0.8rem; }
.warning { background: #fffbe8; border-left: 4px solid #d9a400; padding: 0.3rem 0.8rem; margin: 0.3rem 0; }
figure { margin: 1rem 0; } img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9rem; color: #555; } pre { background: #f6f6f6; padding: 0.6rem; overflow-x: auto; }
"""


def write_report(directory: str | Path) -> Path:
    """Write DIR/report.html for the run in `directory` (holding results.zarr) and return
    its path; FileNotFoundError if there is no results store. Written through a temporary
    file and a rename, so a reader never sees half a page."""
    directory = Path(directory)
    page = render_report(directory)
    path = directory / REPORT_NAME
    partial = path.with_name(f".{path.name}.{uuid.uuid4().hex}.partial")
    partial.write_text(page, encoding="utf-8")
    os.replace(partial, path)
    return path


def render_report(directory: str | Path, source: str | None = None) -> str:
    """The report of the run in `directory` as one HTML string (see the module doc);
    `source` names where it came from in the page's last line (default: the store's path;
    the service gives the job, not its server's folders)."""
    directory = Path(directory)
    root = open_store(directory / "results.zarr")
    scene = stored_scene(root)
    attrs = dict(root.attrs)
    dim = int(attrs.get("dimension", scene.get("dim", 2)))
    time = written_time(root)
    t_reached = float(time[-1]) if time.size else None
    status = attrs.get("status", "unknown")
    complete = status == "complete"
    figures = body_figures(root)
    quality = run_quality(root) if time.size > 1 else None
    plots = plot_run(directory)

    sections = [
        _heading(scene, attrs, status, t_reached),
        _cost_section(scene, attrs, _start_count(root, attrs)),
        _bodies_section(figures, dim, t_reached, complete),
        _quality_section(quality),
        _stages_section(attrs.get("stage_seconds") or {}),
        _plots_section(plots),
        _scene_section(scene),
    ]
    title = html.escape(f"{scene.get('name', 'run')}: {status}")
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        f"<title>{title}</title><style>{_STYLE}</style></head><body>\n"
        + "\n".join(s for s in sections if s)
        + f"\n<p><small>isph-washout {html.escape(__version__)}; from "
        f"{html.escape(source or str(directory / 'results.zarr'))}</small></p>\n</body></html>\n"
    )


def _text(value: object) -> str:
    return html.escape(str(value))


def _number(value: float | None, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.{digits}g}"


def _table(header: list[str], rows: list[list[str]], numeric: set[int] = frozenset()) -> str:
    """An HTML table of already-escaped cells; columns in `numeric` right-aligned."""
    head = "".join(f"<th>{h}</th>" for h in header)
    body = "".join(
        "<tr>"
        + "".join(f"<td class='num'>{c}</td>" if k in numeric else f"<td>{c}</td>" for k, c in enumerate(row))
        + "</tr>"
        for row in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def _heading(scene: dict, attrs: dict, status: str, t_reached: float | None) -> str:
    name = _text(scene.get("name", "run"))
    t_end = scene.get("t_end")
    reached = "no row yet" if t_reached is None else f"t = {t_reached:.4g} s of {_number(t_end)} s simulated"
    lines = [
        f"<h1>{name} ({int(scene.get('dim', 2))}D): {_text(status)}</h1>",
        f"<p>{reached}; {attrs.get('steps', 'n/a')} steps, {attrs.get('n_particles', 'n/a')} particles at "
        f"the end, {attrs.get('threads', 'n/a')} thread(s); dx = {_number(scene['numerics']['dx'])} m, "
        f"engine {_text(attrs.get('engine_version', 'n/a'))}.</p>",
    ]
    if status == "failed":
        lines.append(
            f"<p class='failed'><b>The run failed:</b> {_text(attrs.get('error', 'no reason recorded'))}"
            "<br>The histories up to it are kept and reported below.</p>"
        )
    elif status == "running":
        lines.append(
            "<p class='warning'>The run is still going: this page shows the rows written so far.</p>"
        )
    return "\n".join(lines)


def _start_count(root, attrs: dict) -> int | None:
    """The run's particles at its start: the count at its end (attrs n_particles) less the
    water an inflow added and an outflow took (diagnostics/n_fluid, first row to last)."""
    if "n_particles" not in attrs:
        return None
    n_fluid = root["diagnostics"]["n_fluid"] if "n_fluid" in root["diagnostics"] else None
    if n_fluid is None or n_fluid.shape[0] == 0:
        return None
    rows = written_time(root).size
    return int(attrs["n_particles"] - n_fluid[rows - 1] + n_fluid[0])


def _cost_section(scene: dict, attrs: dict, start_count: int | None) -> str:
    """The estimate made before a run (engine.estimate) against what this one took, and the
    warnings about what the settings weaken in the answer."""
    try:
        cost = estimate(load_scene(scene))
    except (ValueError, KeyError) as exc:  # a store from another engine version
        return f"<h2>Cost</h2><p>No estimate for this scene with this engine: {_text(exc)}</p>"
    took, peak = attrs.get("wall_seconds"), attrs.get("peak_memory_bytes")
    rows = [
        ["particles at the start", f"{cost.n_particles:,}", f"{start_count:,}" if start_count else "n/a"],
        [
            "particles at t_end",
            f"{cost.n_particles_end:,}",
            _text(f"{attrs['n_particles']:,}" if "n_particles" in attrs else "n/a"),
        ],
        ["steps", f"{cost.steps:,}", _text(f"{attrs['steps']:,}" if "steps" in attrs else "n/a")],
        ["wall time, s", _number(cost.wall_seconds, 3), _number(took, 3)],
        [
            "peak memory, MB",
            _number(cost.memory_bytes / 1e6, 3),
            _number(peak / 1e6, 3) if peak else "not recorded",
        ],
    ]
    parts = [
        "<h2>Cost: estimated before the run, and taken</h2>",
        _table(["", "estimate", "this run"], rows, numeric={1, 2}),
    ]
    if took and cost.wall_seconds > 0 and attrs.get("status") == "complete":
        parts.append(
            f"<p>The run took {took / cost.wall_seconds:.2f} times its estimate (the estimate aims "
            "within a factor 2: docs/accuracy-cost.md).</p>"
        )
    if cost.warnings:
        parts.append("<h3>Warnings about the settings</h3>")
        parts += [f"<p class='warning'>{_text(w)}</p>" for w in cost.warnings]
    return "\n".join(parts)


def _bodies_section(figures: dict, dim: int, t_reached: float | None, complete: bool) -> str:
    """Each body's verdict line, as `isph run` prints it (with the check against its shape's
    weight where the figures have one), and its figures."""
    if not figures:
        return ""
    parts = ["<h2>Bodies</h2>"]
    for name, row in figures.items():
        parts.append(f"<h3>{_text(name)} ({_text(row.get('motion'))})</h3>")
        verdict = describe(name, row, dim, t_end=t_reached, complete=complete)
        parts.append(f"<p class='verdict'>{_text(verdict)}</p>")
        cells = []
        for figure, value in row.items():
            if figure == "motion":
                continue
            unit = FIGURE_UNITS.get(figure, "")
            if unit == "N/m in 2D, N in 3D":  # forces in kilonewtons, as the verdict line gives them
                unit, value = ("kN/m" if dim == 2 else "kN"), None if value is None else value / 1e3
            if isinstance(value, dict):
                shown = ", ".join(f"{c} = {_number(v)}" for c, v in value.items())
            elif isinstance(value, str):  # a named outcome (release_cause)
                shown = value
            else:
                shown = _number(value)
            cells.append([_text(figure), _text(shown), _text(unit)])
        parts.append(_table(["figure", "value", "unit"], cells, numeric={1}))
    return "\n".join(parts)


def _quality_section(quality: dict | None) -> str:
    if quality is None:
        return ""
    rows = [[_text(k), _text(_number(v) if isinstance(v, float) else v)] for k, v in quality.items()]
    return "\n".join(
        [
            "<h2>How far the numerics held</h2>",
            f"<p>{_text(describe_quality(quality))}</p>",
            _table(["figure", "value"], rows, numeric={1}),
        ]
    )


def _stages_section(stage_seconds: dict) -> str:
    """Seconds per stage of the step: what each effect the scene asked for cost."""
    total = sum(stage_seconds.values())
    if total <= 0:
        return ""
    ordered = sorted(stage_seconds.items(), key=lambda item: -item[1])
    rows = [[_text(name), f"{seconds:.3g}", f"{seconds / total:.1%}"] for name, seconds in ordered]
    return "\n".join(
        [
            "<h2>What each stage cost</h2>",
            "<p>Wall seconds per stage of the step over the run: an effect the scene did not ask for has "
            "no stage and costs nothing.</p>",
            _table(["stage", "seconds", "share"], rows, numeric={1, 2}),
        ]
    )


def _plots_section(plots: dict[str, Path]) -> str:
    if not plots:
        return ""
    parts = ["<h2>Plots</h2>"]
    for name, path in plots.items():
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(
            f"<figure><img alt='{_text(name)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{_text(name)} ({_text(path.name)})</figcaption></figure>"
        )
    return "\n".join(parts)


def _scene_section(scene: dict) -> str:
    text = json.dumps(scene, indent=2)
    return (
        "<h2>The scene</h2><details><summary>the resolved scene, as run (JSON; "
        "<code>isph run --scene FILE.json</code> runs it again)</summary>"
        f"<pre>{_text(text)}</pre></details>"
    )
