"""A sweep over the particle spacing reports how far each figure has converged
(service/sweep_convergence.py over engine/convergence.py), and whether the bearings'
verdict is the same at every spacing."""

from __future__ import annotations

import csv
import io
import subprocess
import sys

import pytest

from engine.convergence import grid_convergence
from service.sweep_convergence import COLUMNS, convergence_studies, describe_studies, studies_csv


def _row(case: int, dx: float, force: float, released: float | None, status="successful", **parameters):
    body = {
        "body": "girder",
        "motion": "bearing",
        "peak_force_x": force,
        "impact_mean_force_x": 0.5 * force,
        "release_time": released,
        "final_displacement": {"x": 0.0, "z": 0.0},
    }
    return {"case": case, "status": status, "parameters": {"dx": dx} | parameters, "bodies": [body]}


def test_each_group_of_spacings_gets_its_study_of_the_three_finest():
    # force = 100 kN/m + 40 kN/m h^2 at h = 0.25, 0.5, 1 (and a coarser 2 left out), for
    # each friction; a failed case is left out of its group
    spacings = [2.0, 1.0, 0.5, 0.25]
    rows = []
    for friction in (0.3, 0.6):
        for dx in spacings:
            rows.append(
                _row(len(rows), dx, 1e5 + 4e4 * dx**2, 1.5 if friction == 0.3 else None, friction=friction)
            )
    rows.append(_row(len(rows), 0.125, 1.0, None, status="failed", friction=0.3))
    studies = convergence_studies(rows, [r["parameters"]["dx"] for r in rows])
    assert [s["group"] for s in studies] == ["friction=0.3", "friction=0.6"]
    force = studies[0]["figures"]["peak_force_x"]
    assert force.spacings == (0.25, 0.5, 1.0)
    assert force.order == pytest.approx(2.0) and force.extrapolated == pytest.approx(1e5)
    assert force == grid_convergence([0.25, 0.5, 1.0], [1e5 + 4e4 * h**2 for h in (0.25, 0.5, 1.0)])
    assert (
        "release_time" in studies[0]["figures"] and "release_time" not in studies[1]["figures"]
    )  # None: held

    lines = describe_studies(studies)
    assert "convergence with dx (friction=0.3), girder:" in lines
    assert any(
        line.startswith("  peak_force_x: 102.5, 110, 140 kN/m at dx = 0.25, 0.5, 1 m: observed order 2.00")
        for line in lines
    )
    assert (
        "  the bearings gave way at every spacing" in lines
        and "  the bearings held at every spacing" in lines
    )

    table = list(csv.DictReader(io.StringIO(studies_csv(studies))))
    assert list(table[0]) == list(COLUMNS)
    first = next(r for r in table if r["group"] == "friction=0.3" and r["figure"] == "peak_force_x")
    assert float(first["extrapolated"]) == pytest.approx(1e5) and first["unit"] == "N/m in 2D, N in 3D"


def test_a_verdict_that_changes_with_dx_is_called_not_converged():
    rows = [_row(0, 1.0, 9e4, None), _row(1, 0.5, 1.1e5, 1.7), _row(2, 0.25, 1.2e5, 1.6)]
    lines = describe_studies(convergence_studies(rows, [1.0, 0.5, 0.25]))
    assert (
        "  the verdict changes with dx: the bearings gave way at dx = 0.25, 0.5 m and held at dx = 1 m"
        in " ".join(lines)
    )


def test_two_spacings_or_other_parameters_varying_give_no_study():
    two = [_row(0, 1.0, 9e4, None), _row(1, 0.5, 1.1e5, None)]
    assert convergence_studies(two, [1.0, 0.5]) == []
    apart = [
        _row(k, dx, 1e5, None, inflow_velocity=v) for k, (dx, v) in enumerate([(1, 8), (0.5, 10), (0.25, 12)])
    ]
    assert convergence_studies(apart, [1.0, 0.5, 0.25]) == []


def test_isph_sweep_over_dx_writes_and_prints_the_convergence(tmp_path):
    out = tmp_path / "dx"
    done = subprocess.run(
        [sys.executable, "-m", "engine.cli", "sweep", "bridge_washout", "--grid", "dx=1,0.8,0.6",
         "--set", "t_end=1.8", "--set", "girder=fixed", "--out", str(out), "--workers", "2"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert (
        "convergence with dx, girder:" in done.stderr
        and f"convergence: {out / 'convergence.csv'}" in done.stderr
    )
    table = list(csv.DictReader((out / "convergence.csv").open()))
    summary = {r["dx"]: r for r in csv.DictReader((out / "summary.csv").open())}
    force = next(r for r in table if r["figure"] == "impact_mean_force_x")
    assert [float(force[k]) for k in ("dx_fine", "dx_medium", "dx_coarse")] == [0.6, 0.8, 1.0]
    assert float(force["value_fine"]) == float(summary["0.6"]["girder_impact_mean_force_x"]) > 0
    assert force["behaviour"] in ("monotone", "oscillating", "diverging", "unchanged")


def test_the_services_sweep_summary_gives_the_same_convergence_lines(make_settings):
    from service_helpers import client_for, wait_for_sweep

    sweep = {
        "preset": "bridge_washout",
        "parameters": {"t_end": 1.8, "girder": "fixed"},
        "grid": {"dx": [1.0, 0.8, 0.6]},
    }
    with client_for(make_settings(workers=2)) as client:
        answer = client.post("/sweeps", json=sweep)
        assert answer.status_code == 201, answer.text
        done = wait_for_sweep(client, answer.json()["id"])
    assert done["status"] == "successful", [c["message"] for c in done["cases"]]
    summary = done["summary"]
    expected = describe_studies(convergence_studies(summary["rows"], [1.0, 0.8, 0.6]))
    assert summary["convergence"] == expected and expected[0] == "convergence with dx, girder:"
    assert any(line.startswith("  impact_mean_force_x: ") for line in expected)
