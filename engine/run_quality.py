"""How far a finished (or stopped) run held to its numerics, from its stored diagnostics:
what a user weighs beside the figures before trusting them."""

from __future__ import annotations

import numpy as np

from .results import stored_scene


def run_quality(root) -> dict:
    """From the store `root`'s diagnostics over the rows written: the density error
    max |rho/rho0 - 1| (its median and largest over the rows after the first), the rows
    whose pressure solve missed its tolerance, the particles that escaped as spray (the
    counter's last value), and the steps retried with a smaller dt and the wall guard's
    corrections summed over the rows (every step's, unless a history_interval thins them)."""
    n = root["time"].shape[0]
    diagnostics = root["diagnostics"]

    def series(name: str) -> np.ndarray:
        return np.asarray(diagnostics[name][:n]) if name in diagnostics else np.empty(0)

    density = series("density_error")[1:]
    residual = series("ppe_residual")[1:]
    rtol = float(stored_scene(root)["numerics"]["ppe_rtol"])
    escaped = series("escaped")
    return {
        "rows": int(n),
        "density_error_median": float(np.median(density)) if density.size else None,
        "density_error_max": float(density.max()) if density.size else None,
        "ppe_rows_above_tolerance": int(np.count_nonzero(residual > rtol * 1.0001)),
        "escaped": int(escaped[-1]) if escaped.size else 0,
        "retries": int(series("retries").sum()),
        "wall_corrections": int(series("wall_corrections").sum()),
    }


def describe(quality: dict) -> str:
    """One line of run_quality for a person."""
    parts = []
    if quality["density_error_max"] is not None:
        median, largest = quality["density_error_median"], quality["density_error_max"]
        parts.append(f"density error median {median:.1%}, largest {largest:.1%}")
    missed = quality["ppe_rows_above_tolerance"]
    parts.append(
        "the pressure solve met its tolerance on every row"
        if missed == 0
        else f"the pressure solve missed its tolerance on {missed} row(s)"
    )
    parts.append(f"{quality['escaped']} particle(s) left as spray")
    parts.append(f"{quality['retries']} step(s) retried with a smaller dt")
    return "run quality: " + "; ".join(parts) + " (what the spacing buys: docs/accuracy-cost.md)"
