"""How far a finished (or stopped) run held to its numerics, from its stored diagnostics:
what a user weighs beside the figures before trusting them."""

from __future__ import annotations

import numpy as np

from .results import stored_scene, written_time


def run_quality(root) -> dict:
    """From the store `root`'s diagnostics over the rows written: the bulk density error
    (each row's median |rho/rho0 - 1| below the free surface: its median and largest over
    the rows after the first), the largest density error (set near the surface, where the
    kernel sums lose up to the free-surface threshold's 10% to the air), the rows
    whose pressure solve missed its tolerance, the particles that escaped as spray (the
    counter's last value), and the steps retried with a smaller dt and the wall guard's
    corrections summed over the rows (every step's, unless a history_interval thins them)."""
    n = written_time(root).size
    diagnostics = root["diagnostics"]

    def series(name: str) -> np.ndarray:
        return np.asarray(diagnostics[name][:n]) if name in diagnostics else np.empty(0)

    density = series("density_error")[1:]
    bulk = series("density_error_median")[1:]
    residual = series("ppe_residual")[1:]
    rtol = float(stored_scene(root)["numerics"]["ppe_rtol"])
    escaped = series("escaped")
    return {
        "rows": int(n),
        "bulk_density_error": float(np.median(bulk)) if bulk.size else None,
        "bulk_density_error_max": float(bulk.max()) if bulk.size else None,
        "density_error_max": float(density.max()) if density.size else None,
        "ppe_rows_above_tolerance": int(np.count_nonzero(residual > rtol * 1.0001)),
        "escaped": int(escaped[-1]) if escaped.size else 0,
        "retries": int(series("retries").sum()),
        "wall_corrections": int(series("wall_corrections").sum()),
    }


# The stability suite's density bound (tests/stability): beyond it water has been squeezed
# or torn apart, not merely cut off at the free surface (up to the threshold's 10%).
DENSITY_ERROR_BOUND = 0.5


def describe(quality: dict) -> str:
    """One line of run_quality for a person; a density error beyond DENSITY_ERROR_BOUND
    anywhere leads it, since the bulk figures can hide a pocket of squeezed water."""
    parts = []
    largest_anywhere = quality["density_error_max"]
    if largest_anywhere is not None and largest_anywhere > DENSITY_ERROR_BOUND:
        parts.append(
            f"WARNING: the density error reached {largest_anywhere:.0%} (the stability bound is "
            f"{DENSITY_ERROR_BOUND:.0%}): water was squeezed or torn apart somewhere, and the figures "
            "near it are not to be trusted; look at the snapshots and try a smaller dx or cfl"
        )
    if quality["bulk_density_error"] is not None:
        median, largest = quality["bulk_density_error"], quality["bulk_density_error_max"]
        parts.append(f"bulk density error {median:.2%} (at most {largest:.2%})")
    missed = quality["ppe_rows_above_tolerance"]
    parts.append(
        "the pressure solve met its tolerance on every row"
        if missed == 0
        else f"the pressure solve missed its tolerance on {missed} row(s)"
    )
    parts.append(f"{quality['escaped']} particle(s) left as spray")
    parts.append(f"{quality['retries']} step(s) retried with a smaller dt")
    # A clean line says the numerics held, not how close the figures are: a 2D washout at dx
    # 0.5 m and cfl 0.275 had a clean line and a smoothed force peak 3 times its neighbours'.
    return (
        "run quality: "
        + "; ".join(parts)
        + " (how well the numerics held, not an error bar on the figures, which move with dx and cfl: "
        "docs/accuracy-cost.md)"
    )
