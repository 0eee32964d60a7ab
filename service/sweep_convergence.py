"""How far a sweep's figures have converged with the particle spacing: for every group
of successful cases that differ only in `dx` and have three or more spacings, each
body's figures over the three finest (engine.convergence: observed order, Richardson's
extrapolation, GCI), and whether the bearings' verdict is the same at every spacing.
"""

from __future__ import annotations

import csv
import io

from engine.body_figures import FIGURE_UNITS
from engine.convergence import grid_convergence

# The figures a design takes: the forces, the uplift and when and under what the bearings gave way.
STUDIED = (
    "peak_force_x",
    "smoothed_peak_force_x",
    "impact_mean_force_x",
    "peak_uplift",
    "release_time",
    "release_force_x",
    "bearing_utilisation",
)
COLUMNS = (
    "group",
    "body",
    "figure",
    "unit",
    "dx_fine",
    "dx_medium",
    "dx_coarse",
    "value_fine",
    "value_medium",
    "value_coarse",
    "behaviour",
    "order",
    "extrapolated",
    "gci_fine",
    "spread",
)


def convergence_studies(rows: list[dict], spacings: list[float]) -> list[dict]:
    """The studies of a sweep's summary `rows` (service.sweeps.summary_row), `spacings`
    the dx of each row's scene (m). Each is {group, body, dim, figures: {figure:
    GridConvergence}, verdicts: {dx: gave way?} (bearings only)}, group the label of the
    parameters the cases' own values hold besides dx ("" if none)."""
    groups: dict[tuple, list[tuple[float, dict]]] = {}
    for row, dx in zip(rows, spacings):
        if row["status"] != "successful":
            continue
        key = tuple(sorted((k, str(v)) for k, v in row["parameters"].items() if k != "dx"))
        groups.setdefault(key, []).append((float(dx), row))
    studies = []
    for key, members in groups.items():
        finest = {}
        for dx, row in sorted(members, key=lambda member: member[0]):
            finest.setdefault(dx, row)  # one case per spacing: the first
        if len(finest) < 3:
            continue
        chosen = list(finest.items())[:3]
        group = ", ".join(f"{k}={v}" for k, v in key)
        for name in [b["body"] for b in chosen[0][1]["bodies"]]:
            bodies = [next(b for b in row["bodies"] if b["body"] == name) for _, row in chosen]
            figures = {}
            for figure in STUDIED:
                values = [b.get(figure) for b in bodies]
                if all(isinstance(v, (int, float)) for v in values):
                    try:
                        figures[figure] = grid_convergence([dx for dx, _ in chosen], values)
                    except ValueError:  # a non-finite figure: nothing to study
                        continue
            verdicts = (
                {dx: b.get("release_time") is not None for (dx, _), b in zip(chosen, bodies)}
                if bodies[0].get("motion") == "bearing"
                else {}
            )
            dim = 3 if "y" in bodies[0].get("final_displacement", {}) else 2
            studies.append(
                {"group": group, "body": name, "dim": dim, "figures": figures, "verdicts": verdicts}
            )
    return studies


def _scale(figure: str, dim: int) -> tuple[float, str]:
    """Forces in kN/m (2D) or kN (3D), as the runs' own lines give them; others as stored."""
    unit = FIGURE_UNITS.get(figure, "")
    if unit == "N/m in 2D, N in 3D":
        return 1e3, "kN/m" if dim == 2 else "kN"
    return 1.0, "" if unit == "1" else unit


def describe_studies(studies: list[dict]) -> list[str]:
    """Lines for a person: each figure's convergence, then the bearings' verdict over dx."""
    lines = []
    for study in studies:
        where = f" ({study['group']})" if study["group"] else ""
        lines.append(f"convergence with dx{where}, {study['body']}:")
        for figure, result in study["figures"].items():
            scale, unit = _scale(figure, study["dim"])
            lines.append(f"  {result.describe(figure, scale, unit)}")
        verdicts = study["verdicts"]
        if verdicts:
            gave_way = [dx for dx, released in verdicts.items() if released]
            held = [dx for dx, released in verdicts.items() if not released]
            if not held:
                lines.append("  the bearings gave way at every spacing")
            elif not gave_way:
                lines.append("  the bearings held at every spacing")
            else:
                released, kept = (", ".join(f"{d:g}" for d in side) for side in (gave_way, held))
                lines.append(
                    f"  the verdict changes with dx: the bearings gave way at dx = {released} m and held at "
                    f"dx = {kept} m: not converged, run finer (and the force figures above compare the load "
                    "up to a release with the load of a whole run: a fixed girder compares like with like)"
                )
    return lines


def studies_csv(studies: list[dict]) -> str:
    """One row per body and figure (COLUMNS); forces in N/m (2D) or N (3D), as stored."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    for study in studies:
        for figure, result in study["figures"].items():
            writer.writerow(
                [study["group"], study["body"], figure, FIGURE_UNITS.get(figure, "")]
                + [repr(h) for h in result.spacings]
                + [repr(v) for v in result.values]
                + [result.behaviour]
                + ["" if x is None else repr(x) for x in (result.order, result.extrapolated, result.gci_fine)]
                + [repr(result.spread)]
            )
    return buffer.getvalue()
