"""The figures of each body's histories a user asks for first: the force on it, whether
its bearings held and where it ended up, read from a results store (also mid-run: the
rows whose time has been written).
"""

from __future__ import annotations

import math

import numpy as np

from .forces import DESIGN_WINDOW, force_figures
from .results import COMPONENT_LABELS, stored_scene


def _finite(value) -> float | None:
    return float(value) if math.isfinite(value) else None


def _finite_max(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.max()) if finite.size else None


def body_names(root) -> list[str]:
    if "bodies" not in root:
        return []
    return sorted(name for name, _ in root["bodies"].groups())


def body_figures(root) -> dict[str, dict]:
    """{name: {peak_force_x, smoothed_peak_force_x, impact_time, impact_end,
    impact_mean_force_x, peak_uplift, release_time, final_displacement}} of every body in
    the store `root` (a zarr group, engine.results.open_store): the largest force x over
    time (N/m in 2D, N in 3D), the largest of its running mean over
    engine.forces.DESIGN_WINDOW, its mean from the impact to the release (or to the last
    row while the bearings hold: engine.forces.force_figures), the largest force z, the
    first time `released` is 1 (None while the bearings hold) and the last displacement
    (m: x, z in 2D; x, y, z in 3D), with the body's `motion` (fixed, free, bearing). None
    for what the store does not hold yet."""
    motions = {b["name"]: b["motion"] for b in stored_scene(root).get("bodies", [])}
    n = root["time"].shape[0]
    time = np.asarray(root["time"][:n])
    labels = ("x", "z") if int(root.attrs.get("dimension", 2)) == 2 else ("x", "y", "z")
    columns = [COMPONENT_LABELS.index(c) for c in labels]
    figures = {}
    for name in body_names(root):
        base = f"bodies/{name}"
        row = {
            "motion": motions.get(name),
            "peak_force_x": None,
            "smoothed_peak_force_x": None,
            "impact_time": None,
            "impact_end": None,
            "impact_mean_force_x": None,
            "peak_uplift": None,
            "release_time": None,
            "final_displacement": dict.fromkeys(labels),
        }
        if all(f"{base}/{q}" in root for q in ("force", "released", "displacement")) and n > 0:
            force = np.asarray(root[f"{base}/force"][:n])
            released = np.flatnonzero(np.asarray(root[f"{base}/released"][:n]) == 1.0)
            release_time = float(time[released[0]]) if released.size else None
            last = np.asarray(root[f"{base}/displacement"][n - 1])
            streamwise = force_figures(time, force[:, 0], until=release_time)
            row.update(
                peak_force_x=_finite(streamwise.peak),
                smoothed_peak_force_x=_finite(streamwise.smoothed_peak),
                impact_time=_finite(streamwise.impact_time),
                impact_end=_finite(streamwise.impact_end),
                impact_mean_force_x=_finite(streamwise.impact_mean),
                peak_uplift=_finite_max(force[:, 2]),
                release_time=release_time,
                final_displacement={c: _finite(last[k]) for c, k in zip(labels, columns)},
            )
        figures[name] = row
    return figures


def describe(name: str, row: dict, dim: int) -> str:
    """One line of a body's figures for a person (kN/m in 2D, kN in 3D)."""
    unit = "kN/m" if dim == 2 else "kN"

    def kilo(value: float | None) -> str:
        return "n/a" if value is None else f"{value / 1e3:.0f} {unit}"

    parts = [
        f"{name}: streamwise force peak {kilo(row['peak_force_x'])}, "
        f"{DESIGN_WINDOW:g} s mean peak {kilo(row['smoothed_peak_force_x'])}"
    ]
    if row["impact_mean_force_x"] is not None:
        parts.append(
            f"mean {kilo(row['impact_mean_force_x'])} from the impact at t = {row['impact_time']:.3f} s "
            f"to t = {row['impact_end']:.3f} s"
        )
    if row["motion"] == "bearing":
        held = row["release_time"] is None
        parts.append("bearings held" if held else f"bearings gave way at t = {row['release_time']:.3f} s")
    moved = ", ".join(f"{c} = {v:+.3f} m" for c, v in row["final_displacement"].items() if v is not None)
    if moved:
        parts.append(f"final displacement {moved}")
    return "; ".join(parts)
