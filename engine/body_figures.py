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


# Each body's single-valued figures, in the order body_figures gives them.
FIGURES = (
    "peak_force_x",
    "smoothed_peak_force_x",
    "impact_time",
    "impact_end",
    "impact_mean_force_x",
    "peak_uplift",
    "release_time",
    "release_force_x",
    "bearing_utilisation",
)


def empty_figures(motion: str | None, labels) -> dict:
    """A body's figures before its store holds any row: all None (`labels`: the
    displacement's components, x and z in 2D)."""
    return {"motion": motion} | dict.fromkeys(FIGURES) | {"final_displacement": dict.fromkeys(labels)}


def body_figures(root) -> dict[str, dict]:
    """{name: {peak_force_x, smoothed_peak_force_x, impact_time, impact_end,
    impact_mean_force_x, peak_uplift, release_time, release_force_x, bearing_utilisation,
    final_displacement}} of every body in
    the store `root` (a zarr group, engine.results.open_store): the largest force x over
    time (N/m in 2D, N in 3D), the largest of its running mean over
    engine.forces.DESIGN_WINDOW, its mean from the impact to the release (or to the last
    row while the bearings hold: engine.forces.force_figures), the largest force z, the
    first time `released` is 1 (None while the bearings hold) and force x in that row, the
    bearings' largest share of their sliding capacity while they held (bearing_utilisation,
    from the rows recorded) and the last displacement
    (m: x, z in 2D; x, y, z in 3D), with the body's `motion` (fixed, free, bearing). None
    for what the store does not hold yet."""
    scene = stored_scene(root)
    motions = {b["name"]: b["motion"] for b in scene.get("bodies", [])}
    bearings = {b["name"]: b.get("bearing") for b in scene.get("bodies", [])}
    g = next((e["g"] for e in scene.get("effects", []) if e.get("kind") == "gravity"), 0.0)
    masses = {name: attrs.get("mass") for name, attrs in dict(root.attrs.get("bodies", {})).items()}
    n = root["time"].shape[0]
    time = np.asarray(root["time"][:n])
    labels = ("x", "z") if int(root.attrs.get("dimension", 2)) == 2 else ("x", "y", "z")
    columns = [COMPONENT_LABELS.index(c) for c in labels]
    figures = {}
    for name in body_names(root):
        base = f"bodies/{name}"
        row = empty_figures(motions.get(name), labels)
        if all(f"{base}/{q}" in root for q in ("force", "released", "displacement")) and n > 0:
            force = np.asarray(root[f"{base}/force"][:n])
            released = np.flatnonzero(np.asarray(root[f"{base}/released"][:n]) == 1.0)
            release_time = float(time[released[0]]) if released.size else None
            last = np.asarray(root[f"{base}/displacement"][n - 1])
            streamwise = force_figures(time, force[:, 0], until=release_time)
            bearing, mass = bearings.get(name), masses.get(name)
            if motions.get(name) == "bearing" and bearing is not None and mass is not None:
                held = slice(1, released[0]) if released.size else slice(1, n)
                row["bearing_utilisation"] = bearing_utilisation(force[held], mass * g, bearing, labels)
                if released.size:
                    row["release_force_x"] = _finite(force[released[0], 0])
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


def bearing_utilisation(force: np.ndarray, weight: float, bearing: dict, labels) -> float | None:
    """The largest share of their sliding capacity the bearings carried over the rows of
    `force` (N/m in 2D, N in 3D; rows x 3 components): |F_h| / (mu max(W - F_z, 0) + S),
    the release criterion's demand over its capacity (engine/effects/bodies.py), 1 at
    capacity; inf where a horizontal force meets no capacity, None for no rows."""
    if force.shape[0] == 0:
        return None
    horizontal = np.hypot(force[:, 0], force[:, 1]) if "y" in labels else np.abs(force[:, 0])
    capacity = bearing["friction"] * np.maximum(weight - force[:, 2], 0.0) + bearing["shear_capacity"]
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(horizontal > 0, horizontal / capacity, 0.0)
    return _finite_or_inf(float(np.nanmax(share)))


def _finite_or_inf(value: float) -> float | None:
    return value if math.isfinite(value) or value == math.inf else None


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
        if row["release_time"] is None:
            used = row["bearing_utilisation"]
            share = f", at most {used:.0%} of their sliding capacity" if used is not None else ""
            parts.append(f"bearings held{share}")
        else:
            under, used = row["release_force_x"], row["bearing_utilisation"]
            force = f" under a streamwise force of {kilo(under)}" if under is not None else ""
            before = (
                f" (the rows before: at most {used:.0%} of their sliding capacity)"
                if used is not None
                else ""
            )
            parts.append(f"bearings gave way at t = {row['release_time']:.3f} s{force}{before}")
    moved = ", ".join(f"{c} = {v:+.3f} m" for c, v in row["final_displacement"].items() if v is not None)
    if moved:
        parts.append(f"final displacement {moved}")
    return "; ".join(parts)
