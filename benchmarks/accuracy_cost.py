"""The accuracy-cost study (issue 7): error against wall time over particle spacing, PPE
tolerance, stabilization alpha and kernel, and the calibration of the cost model.

    .venv/bin/python benchmarks/accuracy_cost.py [--quick] [--calibrate] [--cases NAME ...]
    .venv/bin/python benchmarks/accuracy_cost.py --from-csv benchmarks/output/accuracy_cost.csv [--calibrate]
    .venv/bin/python benchmarks/accuracy_cost.py --plan [--quick]      (the runs and their estimates only)

Cases and their errors (each run to the preset's t_end unless stated):

- dam_break: RMS of x/L between the simulated surge front and Koshizuka & Oka (1996),
  engine.validation.front_error (the reference times up to the run's t_end).
- hydrostatic_tank (t_end 1 s): pressure error max |p - rho0 g (H - z)| / (rho0 g H) over the fluid
  below the top three layers at t_end (the measure of tests/validation/test_hydrostatic.py; the
  variant against the top particle row H - dx/2 of test_hydrostatic_3d.py is also recorded), and the
  density drift, the largest diagnostics/density_error (max |rho/rho0 - 1| over interior fluid) of the run.
- taylor_green: velocity error at t_end, RMS over the particles of |u - u_exact(x, t)| over the
  analytic amplitude U exp(b t), b = -8 pi^2 nu / L^2 (u_exact: the initial field of
  engine.scene.TaylorGreenFlow times exp(b t)); the energy error max |E/E0 - exp(2 b t)| / exp(2 b t)
  of tests/validation/test_taylor_green.py; the observed order of convergence is the slope of
  log(velocity error) against log(dx) over the dx levels (least squares).
- bridge_washout (girder fixed): peak and time-mean streamwise force on the girder from the impact
  (first |Fx| > 1 kN/m, as benchmarks/washout.py) to t_end, relative to the finest 2D run.

Sweeps: dx over four levels, each half the last; PPE tolerance 1e-2 .. 1e-8, alpha 0 .. 1 and the
two kernels at one middle resolution (the run with every default is shared by all four sweeps).
A few small 3D runs calibrate the 3D cost constants. Every run goes in a fresh subprocess of this
script (`--one JSON`), one at a time, so that its peak resident memory (VmHWM, engine.memory) is its own; the
same subprocess with no run gives the interpreter-plus-imports baseline.

Writes benchmarks/output/accuracy_cost.csv (a row per run, rewritten as the study goes),
accuracy_cost_<case>.png (error against wall time, a curve per swept parameter, Pareto front
marked), accuracy_cost_meta.json (study wall time, baseline, machine) and docs/accuracy-cost.md
(generated from the CSV). --quick writes accuracy_cost_quick.* under benchmarks/output only.
--calibrate fits the cost model (see fit_cost_model; --fit minimax, the default, or robust) and
writes engine/data/cost_model.json (accuracy_cost_quick_cost_model.json with --quick).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUTPUT = ROOT / "benchmarks" / "output"
DOC = ROOT / "docs" / "accuracy-cost.md"
FIGURES = ROOT / "docs" / "figures"  # the study's plots, committed with the page that shows them


def figure_dir(stem: str) -> Path:
    """Where a study's plots go: docs/figures for the full study, benchmarks/output otherwise."""
    return FIGURES if stem == "accuracy_cost" else OUTPUT


def figure_link(stem: str, name: str) -> str:
    """The plot's path as the study's markdown page links it."""
    return f"figures/{name}" if stem == "accuracy_cost" else name


COST_MODEL = ROOT / "engine" / "data" / "cost_model.json"

L_DAM = 0.146  # dam-break column width (m), the preset's default
G = 9.81
RHO0 = 1000.0
TG_NU = 0.01  # Taylor-Green preset: U L / Re with U = L = 1, Re = 100 (m^2/s)
IMPACT_FORCE = 1.0e3  # N/m (2D), N (3D): first |Fx| above this is the impact (benchmarks/washout.py)
SMOOTH_WINDOW = 0.1  # s, window of the running mean for the smoothed peak force (engine.forces)

BASE_RTOL, BASE_ALPHA, BASE_KERNEL = 1e-7, 0.01, "wendland_c2"  # the engine's defaults
SWEEP_RTOL = (1e-2, 1e-4, 1e-6, 1e-8)
SWEEP_ALPHA = (0.0, 1e-3, 0.1, 1.0)
SWEEP_KERNEL = ("cubic_spline",)
QUICK_RTOL, QUICK_ALPHA, QUICK_KERNEL = (1e-2, 1e-8), (0.1,), ("cubic_spline",)

# name: preset, dx levels (full, quick), index of the middle level for the sweeps, fixed params,
# a label for a dx, the metrics (column, axis label), the first being the headline error.
CASES = {
    "dam_break": {
        "preset": "dam_break",
        "levels": [L_DAM / k for k in (10, 20, 40, 80)],
        "quick_levels": [L_DAM / k for k in (10, 20)],
        "middle": 2,
        "quick_middle": 1,
        "params": {},
        "quick_params": {},
        "label": lambda dx: f"L/{L_DAM / dx:.0f}",
        "metrics": [("front_rms", "front error RMS(x/L) vs Koshizuka & Oka", "front error")],
        "title": "Dam break (Koshizuka & Oka 1996), 2D, to T = t sqrt(2g/L) = 3.1",
        "notes": {
            "front_rms": "As docs/validation.md explains, the simulated front runs ahead of the measured "
            "one and refining moves it further ahead: the error measures the inviscid model against an "
            "experiment slowed by its gate and floor friction, not the discretisation; take the coarsest "
            "resolution that resolves what else you need.",
        },
    },
    "hydrostatic_tank": {
        "preset": "hydrostatic_tank",
        "levels": [0.04, 0.02, 0.01, 0.005],
        "quick_levels": [0.04, 0.02],
        "middle": 1,
        "quick_middle": 0,
        "params": {"t_end": 1.0},
        "quick_params": {"t_end": 0.5},
        "label": lambda dx: f"{dx:g} m",
        "metrics": [
            ("pressure_error", "pressure error max|p - rho0 g (H-z)| / rho0 g H", "pressure error"),
            ("density_drift", "density drift max |rho/rho0 - 1| over the run", "density drift"),
        ],
        "title": "Hydrostatic tank, H = 0.6 m, 2D, 1 s",
    },
    "taylor_green": {
        "preset": "taylor_green",
        "levels": [1 / 16, 1 / 32, 1 / 64, 1 / 128],
        "quick_levels": [1 / 16, 1 / 32],
        "middle": 2,
        "quick_middle": 0,
        "params": {},
        "quick_params": {},
        "label": lambda dx: f"1/{1 / dx:.0f}",
        "metrics": [
            ("velocity_error", "velocity error RMS|u - u_exact| / U e^{bt} at t_end", "velocity error"),
            ("energy_error", "energy error max |E/E0 - exact| / exact", "energy error"),
        ],
        "title": "Taylor-Green vortex, Re = 100, to t = 0.5 L/U",
        "notes": {
            "velocity_error": "The lattice start reorganises into a transient (docs/validation.md), so the "
            "error at t_end is not a clean discretisation error and the observed order is not the scheme's.",
            "energy_error": "The energy error is the largest over the run, so it is set by that transient.",
        },
    },
    "bridge_washout": {
        "preset": "bridge_washout",
        "levels": [1.0, 0.5, 0.25, 0.125],
        "quick_levels": [1.0, 0.5],
        "middle": 1,
        "quick_middle": 0,
        "params": {"girder": "fixed"},
        "quick_params": {"girder": "fixed"},
        "label": lambda dx: f"{dx:g} m",
        "metrics": [
            (
                "peak_force_error",
                "peak streamwise force, relative error to the finest run",
                "peak force error",
            ),
            (
                "mean_force_error",
                "mean streamwise force, relative error to the finest run",
                "mean force error",
            ),
        ],
        "title": "Bridge washout, fixed girder, 10 m/s bore, 2D, 3 s",
        "notes": {
            "peak_force_error": "The peak of a single step's force is an impact spike that varies from run "
            "to run; the table also gives the peak of the 0.1 s running mean (peak_force_error_smoothed). "
            "The forces of the tolerance, alpha and kernel runs at 0.5 m scatter without order in the "
            "setting, so a Pareto point picked among them (a single run close to the reference) is partly "
            "chance; the dx levels are the trustworthy guide."
            " These errors are differences from the finest run, dx = 0.125 m, which has not settled either "
            "(its smoothed peak is 15% and its impact mean 14% below the 0.25 m run's), so they are not "
            "error bounds; and the one-step peak that heads the summary table is the figure that moves most "
            "with the settings: read the smoothed peak (peak_force_error_smoothed) and the mean. The study "
            "does not vary cfl, which moves the smoothed peak more than any setting here (engine/forces.py).",
        },
    },
}

# Small 3D runs: (case, preset params, in which study: "quick", "full" or "both"); they calibrate
# the 3D cost constants and give 3D errors.
RUNS_3D = [
    ("hydrostatic_tank", {"dim": 3, "dx": 0.1, "t_end": 0.3}, "both"),
    ("hydrostatic_tank", {"dim": 3, "dx": 0.05, "t_end": 0.3}, "full"),
    ("dam_break", {"dim": 3, "dx": L_DAM / 8, "t_end": 0.1}, "quick"),
    ("dam_break", {"dim": 3, "dx": L_DAM / 8}, "full"),
    ("dam_break", {"dim": 3, "dx": L_DAM / 10}, "full"),
    ("bridge_washout", {"dim": 3, "dx": 1.0, "span": 4.0, "girder": "fixed", "t_end": 2.0}, "full"),
    # Two larger ones: with only runs of at most 13k particles the fitted 3D cost per
    # particle-step was set by their fixed costs, and a 3D washout at dx 0.5 m (28k
    # particles) took 2.6 times its estimate (a user review, 2026-12-22).
    ("dam_break", {"dim": 3, "dx": L_DAM / 16}, "full"),
    ("bridge_washout", {"dim": 3, "dx": 0.5, "span": 4.0, "girder": "fixed", "t_end": 2.0}, "full"),
]

STAGES_ORDER = (
    "neighbours", "density", "predict", "gravity", "viscosity", "pressure", "correct", "bodies",
    "move", "shifting", "inflow", "outflow", "wall_guard", "checks",
)  # fmt: skip

FIELDS = [
    "id", "case", "dim", "sweeps", "dx", "dx_label", "ppe_rtol", "alpha", "kernel", "t_end",
    "status", "error", "t_reached", "n_particles", "n_final", "n_fluid", "steps", "est_steps", "est_dt",
    "wall_seconds", "stepping_seconds", "setup_seconds", "maxrss_bytes", "baseline_bytes", "net_bytes",
    "est_wall_engine", "est_memory_engine", "est_unknowns", "est_n_mean", "est_n_end", "est_at_rest",
    "ppe_iterations_mean", "retries",
    "front_rms", "pressure_error", "pressure_error_top_row", "density_drift", "density_error_end",
    "max_speed_ratio", "velocity_error", "energy_error",
    "impact_time", "peak_fx", "peak_fx_smoothed", "mean_fx", "peak_force_error",
    "peak_force_error_smoothed", "mean_force_error", "stage_seconds", "params", "load_before", "revision",
]  # fmt: skip
TEXT_FIELDS = {
    "id", "case", "sweeps", "dx_label", "kernel", "status", "error", "stage_seconds", "params", "revision",
}  # fmt: skip


# --- the plan -------------------------------------------------------------------------------------


def spec_for(case: str, params: dict, sweeps: list[str], kernel: str = BASE_KERNEL) -> dict:
    cfg = CASES[case]
    dim = int(params.get("dim", 2))
    label = cfg["label"](params["dx"]) + (" 3D" if dim == 3 else "")
    alpha = params.get("alpha", BASE_ALPHA)
    rtol = params.get("ppe_rtol", BASE_RTOL)
    rid = f"{case}:{dim}d:{label.split()[0]}:rtol={rtol:g}:alpha={alpha:g}:{kernel}"
    if "t_end" in params and params["t_end"] != cfg["params"].get("t_end"):
        rid += f":t={params['t_end']:g}"
    return {
        "id": rid,
        "case": case,
        "preset": cfg["preset"],
        "params": params,
        "kernel": kernel,
        "dim": dim,
        "dx_label": label,
        "sweeps": sweeps,
    }


def plan(quick: bool, cases: list[str] | None = None) -> list[dict]:
    """Every run of the study, in order: per case the dx levels, then the sweeps, then 3D."""
    specs = []
    rtols, alphas, kernels = (
        (QUICK_RTOL, QUICK_ALPHA, QUICK_KERNEL) if quick else (SWEEP_RTOL, SWEEP_ALPHA, SWEEP_KERNEL)
    )
    for case, cfg in CASES.items():
        if cases and case not in cases:
            continue
        levels = cfg["quick_levels"] if quick else cfg["levels"]
        middle = cfg["quick_middle"] if quick else cfg["middle"]
        fixed = dict(cfg["quick_params"] if quick else cfg["params"])
        for k, dx in enumerate(levels):
            sweeps = ["dx"] + (["ppe_rtol", "alpha", "kernel"] if k == middle else [])
            specs.append(spec_for(case, {**fixed, "dx": dx}, sweeps))
        mid = {**fixed, "dx": levels[middle]}
        specs += [spec_for(case, {**mid, "ppe_rtol": r}, ["ppe_rtol"]) for r in rtols]
        specs += [spec_for(case, {**mid, "alpha": a}, ["alpha"]) for a in alphas]
        specs += [spec_for(case, mid, ["kernel"], kernel=k) for k in kernels]
    for case, params, which in RUNS_3D:
        if (cases and case not in cases) or which != "both" and which != ("quick" if quick else "full"):
            continue
        specs.append(spec_for(case, dict(params), ["dx_3d"]))
    return specs


def make_scene(spec: dict):
    from engine import build_preset

    scene = build_preset(spec["preset"], **spec["params"])
    if spec["kernel"] != scene.numerics.kernel:
        numerics = scene.numerics.model_copy(update={"kernel": spec["kernel"]})
        scene = scene.model_copy(update={"numerics": numerics})
    return scene


# --- one run (in its own process) -------------------------------------------------------------------


def maxrss_bytes() -> int:
    from engine.memory import peak_resident_bytes

    return peak_resident_bytes()


def front_metrics(spec, scene, summary) -> dict:
    from engine.validation import front_error

    L = spec["params"].get("column_width", L_DAM)
    history = summary.history
    *_, rms = front_error(history["time"], history["diagnostics/front_x"], L)
    return {"front_rms": rms}


def hydrostatic_metrics(spec, scene, summary) -> dict:
    state = summary.state
    dx = scene.numerics.dx
    depth = spec["params"].get("depth", 0.6)
    fluid = state.fluid
    z, p = state.x[fluid, -1], state.p[fluid]
    deep = z < depth - 3 * dx
    scale = RHO0 * G * depth
    error = np.abs(p[deep] - RHO0 * G * (depth - z[deep])).max() / scale
    top_row = np.abs(p[deep] - RHO0 * G * (depth - 0.5 * dx - z[deep])).max() / scale
    history = summary.history
    density = history["diagnostics/density_error"]
    return {
        "pressure_error": float(error),
        "pressure_error_top_row": float(top_row),
        "density_drift": float(density.max()),
        "density_error_end": float(density[-1]),
        "max_speed_ratio": float(history["diagnostics/max_speed"].max() / math.sqrt(G * depth)),
    }


def taylor_green_metrics(spec, scene, summary) -> dict:
    from engine.validation import taylor_green_energy_ratio

    flow = scene.initial_flow
    U, L = float(flow.U), float(flow.L)
    nu = next(e.nu for e in scene.effects if e.kind == "viscosity")
    state = summary.state
    fluid = state.fluid
    x, z = state.x[fluid, 0], state.x[fluid, -1]
    k = 2.0 * math.pi / L
    decay = math.exp(-8.0 * math.pi**2 * nu / L**2 * summary.t)
    u_exact = -U * np.cos(k * x) * np.sin(k * z) * decay
    w_exact = U * np.sin(k * x) * np.cos(k * z) * decay
    u = state.u[fluid]
    rms = math.sqrt(float(np.mean((u[:, 0] - u_exact) ** 2 + (u[:, -1] - w_exact) ** 2)))
    history = summary.history
    t, energy = history["time"], history["diagnostics/kinetic_energy"]
    exact = taylor_green_energy_ratio(t, nu=nu, length=L)
    return {
        "velocity_error": rms / (U * decay),
        "energy_error": float(np.max(np.abs(energy / energy[0] - exact) / exact)),
    }


def washout_metrics(spec, scene, summary) -> dict:
    from engine.forces import force_figures

    history = summary.history
    figures = force_figures(
        history["time"], history["bodies/girder/force"][:, 0], IMPACT_FORCE, SMOOTH_WINDOW
    )
    if math.isnan(figures.impact_time):
        return {
            "impact_time": math.nan,
            "peak_fx": math.nan,
            "mean_fx": math.nan,
            "peak_fx_smoothed": math.nan,
        }
    return {
        "impact_time": figures.impact_time,
        "peak_fx": figures.peak,
        "peak_fx_smoothed": figures.smoothed_peak,
        "mean_fx": figures.impact_mean,
    }


METRICS = {
    "dam_break": front_metrics,
    "hydrostatic_tank": hydrostatic_metrics,
    "taylor_green": taylor_green_metrics,
    "bridge_washout": washout_metrics,
}


def child(spec: dict) -> dict:
    """Run one spec here and now; what the parent records. `case: baseline` runs nothing."""
    import engine  # noqa: F401  (the baseline imports what a run imports)
    import engine.estimate  # noqa: F401
    import engine.validation  # noqa: F401

    if spec.get("case") == "baseline":
        return {"maxrss_bytes": maxrss_bytes()}
    from engine import run

    scene = make_scene(spec)
    start = time.perf_counter()
    summary = run(scene)
    wall = time.perf_counter() - start
    history = summary.history
    iterations = np.asarray(history.get("diagnostics/ppe_iterations", [0.0]), dtype=float)[1:]
    retries = np.asarray(history.get("diagnostics/retries", [0.0]), dtype=float)[1:]
    stepping = float(summary.wall_seconds)
    result = {
        "status": summary.status,
        "error": summary.error or "",
        "t_reached": float(summary.t),
        "steps": int(summary.steps),
        "n_final": int(summary.n_particles),
        "n_fluid": int(summary.n_fluid),
        "wall_seconds": wall,
        "stepping_seconds": stepping,
        "setup_seconds": wall - stepping,
        "ppe_iterations_mean": float(iterations.mean()) if iterations.size else math.nan,
        "retries": float(retries.sum()),
        "stage_seconds": json.dumps({k: round(v, 4) for k, v in summary.stage_seconds.items()}),
    }
    if summary.status == "complete":
        result.update(METRICS[spec["case"]](spec, scene, summary))
    result["maxrss_bytes"] = maxrss_bytes()
    return result


def run_in_subprocess(spec: dict, timeout: float) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--one", json.dumps(spec)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"status": "timeout", "error": f"killed after {timeout:.0f} s"}
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines()
        return {"status": "crashed", "error": lines[-1] if lines else f"exit code {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def measure_baseline(repeats: int = 3) -> float:
    values = [run_in_subprocess({"case": "baseline"}, 120)["maxrss_bytes"] for _ in range(repeats)]
    return float(np.median(values))


# --- the study ------------------------------------------------------------------------------------


def spec_row(spec: dict, estimate) -> dict:
    params = spec["params"]
    from engine import build_preset

    defaults = build_preset(spec["preset"], dx=params["dx"]).numerics
    return {
        "id": spec["id"],
        "case": spec["case"],
        "dim": spec["dim"],
        "sweeps": "+".join(spec["sweeps"]),
        "dx": params["dx"],
        "dx_label": spec["dx_label"],
        "ppe_rtol": params.get("ppe_rtol", defaults.ppe_rtol),
        "alpha": params.get("alpha", defaults.alpha),
        "kernel": spec["kernel"],
        "t_end": estimate.t_end,
        "n_particles": estimate.n_particles,
        "est_steps": estimate.steps,
        "est_dt": estimate.dt,
        "est_wall_engine": estimate.wall_seconds,
        "est_memory_engine": estimate.memory_bytes,
        "est_unknowns": estimate.n_fluid + estimate.n_body,
        "est_n_mean": estimate.n_particles_mean,
        "est_n_end": estimate.n_particles_end,
        "est_at_rest": int(estimate.at_rest),
        "params": json.dumps(params),
    }


def reestimate(rows: list[dict]) -> None:
    """Replace the stored estimates with the current estimator's (the measured columns stay)."""
    from engine.estimate import estimate

    specs = {spec["id"]: spec for spec in plan(False) + plan(True)}
    for row in rows:
        spec = specs.get(row["id"])
        if spec is None:
            continue
        est = estimate(make_scene(spec))
        row.update(est_steps=est.steps, est_dt=est.dt)
        row.update(est_wall_engine=est.wall_seconds, est_memory_engine=est.memory_bytes)
        row.update(est_unknowns=est.n_fluid + est.n_body, est_at_rest=int(est.at_rest))
        row.update(est_n_mean=est.n_particles_mean, est_n_end=est.n_particles_end)


def write_csv(rows: list[dict], path: Path) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _fmt(row.get(k)) for k in FIELDS})


def _fmt(value):
    if value is None:
        return ""
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return value


def read_csv(path: Path) -> list[dict]:
    rows = []
    with open(path, newline="") as fh:
        for raw in csv.DictReader(fh):
            row = {}
            for key, value in raw.items():
                if key in TEXT_FIELDS:
                    row[key] = value
                elif value in ("", None):
                    row[key] = math.nan
                else:
                    row[key] = float(value)
            for key in ("dim", "steps", "est_steps", "n_particles", "n_final"):
                if not math.isnan(row.get(key, math.nan)):
                    row[key] = int(row[key])
            rows.append(row)
    return rows


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import scipy

    return (
        f"{os.cpu_count()} cores ({cpu}), {platform.system()} {platform.machine()}, Python "
        f"{platform.python_version()}, NumPy {np.__version__}, SciPy {scipy.__version__}"
    )


def engine_source_hash() -> str:
    """SHA-1 (10 digits) of the engine's Python sources as they are on disk: what a run imports."""
    import hashlib

    digest = hashlib.sha1()
    for path in sorted((ROOT / "engine").rglob("*.py")):
        digest.update(str(path.relative_to(ROOT)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:10]


def git_revision() -> str:
    """'<HEAD> engine-src <hash>': the commit and the engine sources actually on disk."""
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
        ).stdout.strip()
    except OSError:
        rev = "unknown"
    return f"{rev} engine-src {engine_source_hash()}"


def engine_versions(rows: list[dict]) -> list[str]:
    """The distinct engine versions of the rows: the source hash where recorded, else the git tree
    of engine/ at the recorded commit (commits that only touched other files do not count)."""
    versions = {}
    for r in rows:
        text = r.get("revision") or ""
        if not text:
            continue
        if "engine-src" in text:
            key = text.split("engine-src")[1].strip()
        else:
            head = text.split()[0]
            try:
                key = (
                    subprocess.run(
                        ["git", "rev-parse", f"{head}:engine"], capture_output=True, text=True, cwd=ROOT
                    ).stdout.strip()
                    or head
                )
            except OSError:
                key = head
        versions.setdefault(key, text)
    return list(versions.values())


def study(specs: list[dict], csv_path: Path, meta_path: Path, command: str) -> list[dict]:
    from engine import build_preset  # noqa: F401
    from engine.estimate import estimate

    started = time.perf_counter()
    revision_start = git_revision()
    baseline = measure_baseline()
    print(f"baseline (interpreter + imports, no run): {baseline / 1e6:.1f} MB", flush=True)
    rows = []
    for k, spec in enumerate(specs, start=1):
        est = estimate(make_scene(spec))
        row = spec_row(spec, est)
        timeout = max(600.0, 10.0 * est.wall_seconds)
        row["load_before"] = os.getloadavg()[0]  # other jobs on the shared machine
        row["revision"] = git_revision()  # the engine may change under a long study
        row.update(run_in_subprocess(spec, timeout))
        row["baseline_bytes"] = baseline
        if "maxrss_bytes" in row:
            row["net_bytes"] = row["maxrss_bytes"] - baseline
        rows.append(row)
        finish_rows(rows)
        write_csv(rows, csv_path)
        print(progress_line(k, len(specs), row, time.perf_counter() - started), flush=True)
    total = time.perf_counter() - started
    meta = {
        "command": command,
        "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "study_seconds": round(total, 1),
        "runs": len(rows),
        "baseline_bytes": baseline,
        "machine": machine(),
        "revision_start": revision_start,
        "revision": git_revision(),
    }
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")
    print(f"study done: {len(rows)} runs in {total:.0f} s; wrote {csv_path}", flush=True)
    return rows


def progress_line(k: int, n: int, row: dict, elapsed: float) -> str:
    case = row["case"]
    metrics = [m[0] for m in CASES[case]["metrics"]]
    errors = ", ".join(f"{m} {row[m]:.3g}" for m in metrics + ["peak_fx", "mean_fx"] if _finite(row.get(m)))
    mem = row.get("maxrss_bytes", math.nan) / 1e6
    return (
        f"[{k}/{n} {elapsed:.0f} s] {row['id']}: {row['status']}"
        + (f" ({row['error'][:160]})" if row.get("error") else "")
        + f"; N {row['n_particles']}, {row.get('steps', '?')} steps (est {row['est_steps']}), "
        f"{row.get('wall_seconds', math.nan):.1f} s (est {row['est_wall_engine']:.1f}), "
        f"{mem:.0f} MB; {errors}"
    )


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def finish_rows(rows: list[dict]) -> None:
    """Errors that need other runs: the washout forces against the finest complete 2D dx run."""
    wash = [
        r
        for r in rows
        if r["case"] == "bridge_washout"
        and r["dim"] == 2
        and "dx" in r["sweeps"].split("+")
        and r.get("status") == "complete"
        and _finite(r.get("peak_fx"))
    ]
    if not wash:
        return
    ref = min(wash, key=lambda r: r["dx"])
    for r in rows:
        if r["case"] != "bridge_washout" or r["dim"] != 2:
            continue
        for col, src in (
            ("peak_force_error", "peak_fx"),
            ("peak_force_error_smoothed", "peak_fx_smoothed"),
            ("mean_force_error", "mean_fx"),
        ):
            if r is ref:
                r[col] = 0.0
            elif _finite(r.get(src)) and _finite(ref.get(src)):
                r[col] = abs(r[src] - ref[src]) / abs(ref[src])
            else:
                r[col] = math.nan


# --- the cost model -------------------------------------------------------------------------------


FIT_METHODS = ("minimax", "robust")


def fit_log(predict, p0, y: np.ndarray, method: str = "minimax") -> np.ndarray:
    """Positive parameters p of a model y ~ predict(p), fitted on the log residuals
    r = log(predict(p)) - log(y), in log p (so p stays positive).

    Log residuals are what a factor-of-2 target measures (a ratio, either way). "robust" minimises
    the soft-L1 norm of r with a 10% scale (residuals beyond about 10% count linearly, so one odd
    run - a busy moment of the shared machine - pulls less than in least squares); "minimax"
    starts there and minimises max |r| (Nelder-Mead), the worst ratio itself, plus 1% of the RMS
    of r, which breaks the ties when a range of p gives the same worst ratio."""
    from scipy.optimize import least_squares, minimize

    def residual(q):
        return np.log(predict(np.exp(q))) - np.log(y)

    q = least_squares(residual, x0=np.log(p0), loss="soft_l1", f_scale=0.1).x
    if method == "minimax":
        for _ in range(4):  # restarts: the max of |r| is not smooth
            q = minimize(
                lambda v: np.max(np.abs(residual(v))) + 0.01 * np.sqrt(np.mean(residual(v) ** 2)),
                q,
                method="Nelder-Mead",
                options={"xatol": 1e-7, "fatol": 1e-10, "maxiter": 8000},
            ).x
    return np.exp(q)


def fit_affine_log(n: np.ndarray, y: np.ndarray, method: str = "minimax") -> tuple[float, float]:
    """a, b > 0 of y = a + b n by fit_log."""
    if n.size < 2 or np.ptp(n) == 0:
        return float(np.median(y)) * 0.5, float(np.median(y / n)) * 0.5
    a0, b0 = np.linalg.lstsq(np.c_[1.0 / y, n / y], np.ones_like(y), rcond=None)[0]
    a0 = a0 if a0 > 0 else 0.1 * float(np.min(y))
    b0 = b0 if b0 > 0 else float(np.median(y / n))
    a, b = fit_log(lambda p: p[0] + p[1] * n, [a0, b0], y, method)
    return float(a), float(b)


def _count(row: dict, key: str) -> float:
    value = row.get(key, math.nan)
    return float(value) if _finite(value) else float(row["n_particles"])  # rows without the column


def mean_particles(row: dict) -> float:
    """The run's mean particle count as the estimate counts it (engine.estimate.particle_counts:
    an inflow's particles added at a steady rate): the time's N."""
    return _count(row, "est_n_mean")


def mean_unknowns(row: dict) -> float:
    return row["est_unknowns"] + mean_particles(row) - row["n_particles"]


def end_particles(row: dict) -> float:
    """The count at t_end as the estimate counts it: the memory's N."""
    return _count(row, "est_n_end")


def calibration_rows(rows: list[dict]) -> list[dict]:
    return [
        r
        for r in rows
        if r.get("status") == "complete"
        and _finite(r.get("wall_seconds"))
        and r.get("steps", 0) > 0
        and _finite(r.get("maxrss_bytes"))
        and _finite(r.get("est_unknowns"))
    ]


def _iteration_law(k: float, q: float, rest: float) -> dict:
    return {"ppe_iterations_per_decade": k, "ppe_alpha_factor": q, "ppe_iterations_at_rest": rest}


def expected_iterations(constants: dict, row: dict) -> float:
    """The engine's expected PPE iterations per step for a run (engine.estimate.CostFigures)."""
    from engine.estimate import expected_ppe_iterations

    return expected_ppe_iterations(
        row["ppe_rtol"],
        row["alpha"],
        bool(row["est_at_rest"]),
        constants.get("ppe_iterations_per_decade", 0.0),
        constants.get("ppe_alpha_factor", 0.0),
        constants.get("ppe_iterations_at_rest", 0.0),
    )


def fit_iterations(rows: list[dict], method: str) -> dict:
    """The estimate's law of PPE iterations per step (engine/estimate.py), over both dimensions:
    I_rest the mean over the runs at rest; k and q fitted (fit_log) to the mean iterations of
    the runs in motion, I = k log10(1/rtol) (1 + q alpha)."""
    rest = [r["ppe_iterations_mean"] for r in rows if r["est_at_rest"] and _finite(r["ppe_iterations_mean"])]
    moving = [r for r in rows if not r["est_at_rest"] and r["ppe_iterations_mean"] > 0]
    decades = np.array([math.log10(1.0 / r["ppe_rtol"]) for r in moving])
    alpha = np.array([r["alpha"] for r in moving])
    measured = np.array([r["ppe_iterations_mean"] for r in moving])
    k, q = fit_log(lambda p: p[0] * decades * (1.0 + p[1] * alpha), [2.0, 1.0], measured, method)
    return _iteration_law(
        float(f"{k:.4g}"), float(f"{q:.4g}"), float(f"{np.mean(rest) if rest else 0.0:.4g}")
    )


def fit_cost_model(rows: list[dict], method: str = "minimax") -> dict:
    """The estimate's constants (engine/estimate.py) from the complete runs.

    First the iteration law (fit_iterations). Then wall / est_steps = step_seconds +
    particle_step_seconds N + iteration_seconds N_u I, with step_seconds and particle_step_seconds
    per dimension and iteration_seconds shared (one CG iteration costs the same per unknown in
    2D and 3D; the few 3D runs alone do not separate it from the per-particle cost), fitted
    together by fit_log; peak RSS = base_bytes + particle_bytes N per dimension by fit_affine_log.
    N is the scene's mean particle count over the run and N_u its mean fluid and body particles
    (est_n_mean: an inflow adds particles at a steady rate), the memory's N the count at t_end
    (est_n_end), est_steps the steps of the engine's
    time-step rule, all as engine.estimate counts them, so that the fitted
    constants make the estimate itself match the measurements (they absorb the rule's systematic
    difference from the steps taken, which the report gives); wall is the whole run() call, set-up
    included. The per-stage figures are each stage's seconds over the particle-steps taken, summed
    over the runs that have the stage (measured, not fitted)."""
    sel = calibration_rows(rows)
    present = [d for d in (2, 3) if sum(1 for r in sel if r["dim"] == d) >= 2]
    sel = [r for r in sel if r["dim"] in present]
    if not sel:
        return {}
    law = fit_iterations(sel, method)
    n = np.array([mean_particles(r) for r in sel], dtype=float)
    work = np.array([mean_unknowns(r) * expected_iterations(law, r) for r in sel])
    per_step = np.array([r["wall_seconds"] / r["est_steps"] for r in sel])
    slot = np.array([present.index(r["dim"]) for r in sel])

    def predict(p):
        a, b = p[0 : 2 * len(present) : 2], p[1 : 2 * len(present) : 2]
        return a[slot] + b[slot] * n + p[-1] * work

    start = []
    for d in present:
        start += [
            1e-3,
            float(np.median(per_step[slot == present.index(d)] / n[slot == present.index(d)])) * 0.5,
        ]
    p = fit_log(predict, start + [1e-7], per_step, method)
    dims = {}
    for index, dim in enumerate(present):
        mine = [r for r in sel if r["dim"] == dim]
        a, b = p[2 * index], p[2 * index + 1]
        a = a if a >= 1e-6 else 0.0  # the fit sent the fixed cost to zero (log a -> -inf): write 0
        m0, m1 = fit_affine_log(
            np.array([end_particles(r) for r in mine], dtype=float),
            np.array([r["maxrss_bytes"] for r in mine], dtype=float),
            method,
        )
        # Over the runs that have the stage: bodies, inflow and the like would otherwise be
        # diluted by every scene without them (the washout's bodies 1% of a step, not 6%).
        # The CG work inside the pressure stage's seconds (unknown-iterations), over the same
        # runs, so that a scene's pressure share can follow its own expected iterations.
        totals: dict[str, float] = {}
        particle_steps: dict[str, float] = {}
        cg_work = 0.0
        pressure_rate, cg_rate = [], []  # per run: pressure seconds and CG work per particle-step
        for r in mine:
            stages = json.loads(r["stage_seconds"] or "{}")
            for stage, secs in stages.items():
                totals[stage] = totals.get(stage, 0.0) + secs
                particle_steps[stage] = particle_steps.get(stage, 0.0) + r["steps"] * mean_particles(r)
            if "pressure" in stages:
                cg_work += r["steps"] * mean_unknowns(r) * expected_iterations(law, r)
                if r["steps"] > 0 and r.get("ppe_iterations_mean") not in (None, ""):
                    pressure_rate.append(stages["pressure"] / (r["steps"] * mean_particles(r)))
                    cg_rate.append(mean_unknowns(r) * float(r["ppe_iterations_mean"]) / mean_particles(r))
        # The pressure stage's measured seconds per unknown-iteration: the slope of its seconds
        # per particle-step against the runs' CG work per particle-step (least squares), which
        # the stage shares move a scene's pressure share by. The fitted iteration_seconds is
        # shared by the wall model of both dimensions and stands for more than the stage.
        slope = float(np.polyfit(cg_rate, pressure_rate, 1)[0]) if len(set(cg_rate)) > 1 else 0.0
        order = sorted(totals, key=lambda s: STAGES_ORDER.index(s) if s in STAGES_ORDER else 99)
        cg_per_particle_step = cg_work / particle_steps["pressure"] if "pressure" in particle_steps else 0.0
        dims[str(dim)] = {
            "step_seconds": float(f"{a:.4g}"),
            "particle_step_seconds": float(f"{b:.4g}"),
            "iteration_seconds": float(f"{p[-1]:.4g}"),
            **law,
            "base_bytes": float(f"{m0:.4g}"),
            "particle_bytes": float(f"{m1:.4g}"),
            "stage_particle_step_seconds": {s: float(f"{totals[s] / particle_steps[s]:.3g}") for s in order},
            "stage_iterations_per_particle_step": float(f"{cg_per_particle_step:.4g}"),
            "pressure_iteration_seconds": float(f"{max(slope, 0.0):.4g}"),
        }
    return dims


def ratios(rows: list[dict], dims: dict) -> list[dict]:
    """Estimated over measured steps, wall seconds and peak memory for every complete run, the
    estimate being the engine's (its steps, N, N_u and scene at rest) with the constants `dims`."""
    out = []
    for r in calibration_rows(rows):
        c = dims.get(str(r["dim"]))
        if c is None:
            continue
        steps = r["est_steps"]
        iterations = expected_iterations(c, r)
        wall = steps * (
            c["step_seconds"]
            + c["particle_step_seconds"] * mean_particles(r)
            + c.get("iteration_seconds", 0.0) * mean_unknowns(r) * iterations
        )
        memory = c["base_bytes"] + c["particle_bytes"] * end_particles(r)
        out.append(
            {
                "row": r,
                "steps": steps / r["steps"],
                "wall": wall / r["wall_seconds"],
                "memory": memory / r["maxrss_bytes"],
                "iterations": iterations / r["ppe_iterations_mean"]
                if r["ppe_iterations_mean"] > 0 and not r["est_at_rest"]
                else math.nan,  # at rest a fraction of an iteration: its ratio says nothing
                "est_iterations": iterations,
                "est_wall": wall,
                "est_memory": memory,
            }
        )
    return out


def worst(values) -> float:
    values = [v for v in values if _finite(v) and v > 0]
    return max((max(v, 1.0 / v) for v in values), default=math.nan)


def write_cost_model(
    dims: dict, path: Path, rows: list[dict], meta: dict, csv_path: Path, method: str
) -> None:
    rs = ratios(rows, dims)
    source = (
        f"benchmarks/accuracy_cost.py --calibrate from {csv_path.relative_to(ROOT)} "
        f"({len(calibration_rows(rows))} complete runs of the study of {meta.get('date', '?')}, "
        f"{meta.get('command', '?')}); engine {meta.get('revision', '?')}; {meta.get('machine', machine())}; "
        f"{method} fit (see fit_cost_model) of the log ratios of the PPE iterations, of wall / estimated "
        "steps and of peak RSS; "
        f"worst estimate/measured ratio over the runs: steps {worst(r['steps'] for r in rs):.2f}, "
        f"wall {worst(r['wall'] for r in rs):.2f}, memory {worst(r['memory'] for r in rs):.2f}"
    )
    path.write_text(json.dumps({"source": source, "dims": dims}, indent=2) + "\n")


# --- plots ----------------------------------------------------------------------------------------


SWEEP_STYLE = {
    "dx": ("C0", "o", "dx"),
    "ppe_rtol": ("C1", "s", "PPE tolerance"),
    "alpha": ("C2", "^", "alpha"),
    "kernel": ("C3", "D", "kernel"),
    "dx_3d": ("C4", "v", "dx (3D)"),
}


def in_sweep(row: dict, sweep: str) -> bool:
    return sweep in row["sweeps"].split("+")


def point_label(row: dict, sweep: str) -> str:
    if sweep in ("dx", "dx_3d"):
        return row["dx_label"].replace(" 3D", "")
    if sweep == "ppe_rtol":
        return f"{row['ppe_rtol']:.0e}"
    if sweep == "alpha":
        return f"{row['alpha']:g}"
    return "cubic" if row["kernel"] == "cubic_spline" else "wendland"


def sweep_rows(rows: list[dict], sweep: str) -> list[dict]:
    sel = [r for r in rows if in_sweep(r, sweep)]
    key = {"dx": "dx", "dx_3d": "dx", "ppe_rtol": "ppe_rtol", "alpha": "alpha", "kernel": "kernel"}[sweep]
    return sorted(sel, key=lambda r: (r["case"], -r[key]) if key == "dx" else (r["case"], r[key]))


def ok(row: dict, metric: str) -> bool:
    return row.get("status") == "complete" and _finite(row.get(metric)) and row[metric] > 0


def pareto(rows: list[dict], metric: str) -> list[dict]:
    """The runs no other run beats in both wall time and error (2D only), cheapest first."""
    pts = sorted(
        (r for r in rows if r["dim"] == 2 and ok(r, metric)), key=lambda r: (r["wall_seconds"], r[metric])
    )
    front, best = [], math.inf
    for r in pts:
        if r[metric] < best:
            front.append(r)
            best = r[metric]
    return front


def plot_case(case: str, rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    cfg = CASES[case]
    metrics = cfg["metrics"]
    fig, axes = plt.subplots(1, len(metrics), figsize=(7.5 * len(metrics), 5.8), squeeze=False)
    for ax, (metric, label, _) in zip(axes[0], metrics):
        for sweep, (colour, marker, name) in SWEEP_STYLE.items():
            sel = [r for r in sweep_rows(rows, sweep) if ok(r, metric)]
            if not sel:
                continue
            x = [r["wall_seconds"] for r in sel]
            y = [r[metric] for r in sel]
            ax.plot(x, y, "-", marker=marker, color=colour, label=name, alpha=0.8, markersize=7)
            for r in sel:
                if sweep != "dx" and in_sweep(r, "dx"):
                    continue  # the shared default run is labelled once, on the dx curve
                ax.annotate(
                    point_label(r, sweep),
                    (r["wall_seconds"], r[metric]),
                    fontsize=7,
                    xytext=(4, 3),
                    textcoords="offset points",
                    color=colour,
                )
        front = pareto(rows, metric)
        if front:
            xs = [r["wall_seconds"] for r in front]
            ys = [r[metric] for r in front]
            ax.step(
                xs + [xs[-1] * 3],
                ys + [ys[-1]],
                where="post",
                color="k",
                ls="--",
                lw=1.2,
                label="Pareto front",
            )
            ax.plot(xs, ys, "o", mfc="none", mec="k", markersize=13, mew=1.5)
        failed = [r for r in rows if r.get("status") != "complete"]
        if failed:
            names = "; ".join(f"{r['id'].split(':', 2)[2]} {r['status']}" for r in failed)
            ax.text(
                0.01,
                0.01,
                "not plotted (failed): " + names,
                transform=ax.transAxes,
                fontsize=6,
                va="bottom",
                wrap=True,
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("wall time of the run (s)")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.suptitle(cfg["title"] + ": error against wall time")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_cost(rs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(13, 5.5))
    for k, case in enumerate(CASES):
        for dim, marker in ((2, "o"), (3, "^")):
            sel = [r for r in rs if r["row"]["case"] == case and r["row"]["dim"] == dim]
            if not sel:
                continue
            n = [r["row"]["n_particles"] for r in sel]
            ax_t.plot(n, [r["wall"] for r in sel], marker, color=f"C{k}", label=f"{case} {dim}D")
            ax_m.plot(n, [r["memory"] for r in sel], marker, color=f"C{k}", label=f"{case} {dim}D")
    for ax, name in ((ax_t, "wall time"), (ax_m, "peak memory")):
        ax.axhspan(0.5, 2.0, color="0.92", zorder=0)
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(0.25, 4.0)
        ax.set_xlabel("particles (initial)")
        ax.set_ylabel(f"estimated / measured {name}")
        ax.grid(True, which="both", alpha=0.3)
    ax_t.legend(fontsize=7)
    fig.suptitle("Cost model: estimate over measurement per run (grey band: factor 2)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- the report -----------------------------------------------------------------------------------


def g3(x, digits: int = 3) -> str:
    if not _finite(x):
        return "-"
    return f"{x:.{digits}g}"


def ceil2(x: float) -> str:
    """x rounded up to two significant digits."""
    if not _finite(x) or x <= 0:
        return g3(x)
    e = math.floor(math.log10(x)) - 1
    return f"{math.ceil(x / 10**e - 1e-9) * 10**e:.2g}"


def pct(x: float, ref: float) -> str:
    return f"{(x / ref - 1) * 100:+.0f}%"


def seconds(x: float) -> str:
    if not _finite(x):
        return "-"
    return f"{x:.0f} s" if x >= 10 else f"{x:.1f} s"


def settings(row: dict, case_rows: list[dict]) -> str:
    text = f"dx = {row['dx_label']}"
    if row["ppe_rtol"] != BASE_RTOL:
        text += f", ppe_rtol = {row['ppe_rtol']:.0e}"
    if row["alpha"] != BASE_ALPHA:
        text += f", alpha = {row['alpha']:g}"
    if row["kernel"] != BASE_KERNEL:
        text += f", kernel {row['kernel']}"
    return text


def run_table(case: str, rows: list[dict]) -> list[str]:
    metrics = [m[0] for m in CASES[case]["metrics"]]
    extra = {
        "hydrostatic_tank": ["pressure_error_top_row", "max_speed_ratio"],
        "taylor_green": [],
        "dam_break": [],
        "bridge_washout": ["peak_fx", "peak_fx_smoothed", "mean_fx", "peak_force_error_smoothed"],
    }[case]
    cols = metrics + extra
    head = [
        "sweep",
        "dim",
        "dx",
        "ppe_rtol",
        "alpha",
        "kernel",
        "particles",
        "steps",
        "PPE it",
        "wall s",
        "peak MB (net)",
        "status",
    ] + cols
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        unit = 1e3 if r["dim"] == 2 else 1e6
        vals = []
        for c in cols:
            if c in ("peak_fx", "peak_fx_smoothed", "mean_fx"):
                vals.append(g3(r.get(c, math.nan) / unit))
            else:
                vals.append(g3(r.get(c, math.nan)))
        status = r["status"] if r["status"] == "complete" else f"**{r['status']}**: {short(r['error'])}"
        lines.append(
            "| "
            + " | ".join(
                [
                    r["sweeps"].replace("+", ", "),
                    str(r["dim"]),
                    r["dx_label"].replace(" 3D", ""),
                    f"{r['ppe_rtol']:.0e}",
                    f"{r['alpha']:g}",
                    r["kernel"].replace("_", " "),
                    str(r["n_particles"]),
                    str(r.get("steps", "-")),
                    g3(r.get("ppe_iterations_mean")),
                    g3(r.get("wall_seconds")),
                    f"{r.get('maxrss_bytes', math.nan) / 1e6:.0f} ({r.get('net_bytes', math.nan) / 1e6:.0f})",
                    status,
                ]
                + vals
            )
            + " |"
        )
    return lines


def short(error: str) -> str:
    text = (error or "").strip().splitlines()[0] if (error or "").strip() else ""
    return text[:140].replace("|", "\\|")


def order_fit(rows: list[dict], metric: str) -> tuple[float, list[float]]:
    sel = sorted(
        (r for r in rows if r["dim"] == 2 and in_sweep(r, "dx") and ok(r, metric)), key=lambda r: -r["dx"]
    )
    if len(sel) < 2:
        return math.nan, []
    dx = np.log([r["dx"] for r in sel])
    e = np.log([r[metric] for r in sel])
    slope = float(np.polyfit(dx, e, 1)[0])
    pairs = [float((e[k] - e[k + 1]) / (dx[k] - dx[k + 1])) for k in range(len(sel) - 1)]
    return slope, pairs


def advice(case: str, rows: list[dict]) -> list[str]:
    """Plain statements computed from the numbers."""
    cfg = CASES[case]
    out = []
    for metric, _, name in cfg["metrics"]:
        levels = sorted((r for r in rows if r["dim"] == 2 and in_sweep(r, "dx")), key=lambda r: -r["dx"])
        good = [r for r in levels if ok(r, metric) or (r.get("status") == "complete" and r.get(metric) == 0)]
        if good:
            steps = ", ".join(
                f"{r['dx_label']}: {g3(r[metric])} in {seconds(r['wall_seconds'])}" for r in good
            )
            errs = [r[metric] for r in good if ok(r, metric)]
            if len(errs) >= 2 and all(b < a for a, b in zip(errs, errs[1:])):
                trend = "falls at every refinement"
            elif len(errs) >= 2 and errs[-1] < errs[0]:
                trend = "falls overall, not at every refinement"
            elif len(errs) >= 2:
                trend = "does **not** fall with refinement"
            else:
                trend = "cannot be judged (one level)"
            slope, _ = order_fit(rows, metric)
            order = f" (observed order {slope:.2f})" if trend.startswith("falls") and _finite(slope) else ""
            out.append(f"- **{name}** over dx ({steps}): the error {trend}{order}.")
            if case == "hydrostatic_tank" and metric == "pressure_error":
                top = [r for r in good if ok(r, "pressure_error_top_row")]
                s_top, _ = order_fit(rows, "pressure_error_top_row")
                out.append(
                    "  Against the top particle row H - dx/2, where the free-surface condition p = 0 sits "
                    "(the reference of tests/validation/test_hydrostatic_3d.py), the error is "
                    + ", ".join(f"{r['dx_label']}: {g3(r['pressure_error_top_row'])}" for r in top)
                    + f" (observed order {g3(s_top)}): most of the error against H is that half-spacing "
                    "offset."
                )
            note = cfg.get("notes", {}).get(metric)
            if note and "not" in trend:
                out.append(f"  {note}")
        if case == "bridge_washout" and good:
            out.append(
                f"  (errors against the finest run, dx = {min(good, key=lambda r: r['dx'])['dx_label']}, "
                "which is 0 by definition and is not plotted.)"
            )
        front = pareto(rows, metric)
        if front:
            parts, seen = [], set()
            for r in front:  # cheapest first; keep the cheapest run for each rounded target
                target = ceil2(r[metric])
                if target in seen:
                    continue
                seen.add(target)
                article = "an" if name[0] in "aeiou" else "a"
                parts.append(
                    f"for {article} {name} <= {target} use {settings(r, rows)}: "
                    f"about {seconds(r['wall_seconds'])} "
                    f"({r['n_particles']} particles, {r['maxrss_bytes'] / 1e6:.0f} MB)"
                )
            out.append(
                "- Cheapest settings for a target (the Pareto front, 2D runs): " + "; ".join(parts) + "."
            )
        middle = [
            r
            for r in rows
            if r["dim"] == 2
            and any(in_sweep(r, s) for s in ("ppe_rtol", "alpha", "kernel"))
            and ok(r, metric)
        ]
        if len(middle) > 2:
            lo, hi = min(r[metric] for r in middle), max(r[metric] for r in middle)
            out.append(
                f"- Over the {len(middle)} complete tolerance, alpha and kernel runs at dx = "
                f"{middle[0]['dx_label']} the {name} spans {g3(lo)} to {g3(hi)}."
            )
        base = next(
            (
                r
                for r in rows
                if in_sweep(r, "ppe_rtol")
                and r["ppe_rtol"] == BASE_RTOL
                and r["alpha"] == BASE_ALPHA
                and r["kernel"] == BASE_KERNEL
                and r["dim"] == 2
            ),
            None,
        )
        if base is None or not ok(base, metric):
            continue
        tol = sorted(
            (r for r in rows if in_sweep(r, "ppe_rtol") and r is not base), key=lambda r: -r["ppe_rtol"]
        )
        if tol:
            parts = []
            for r in tol:
                if ok(r, metric):
                    parts.append(
                        f"{r['ppe_rtol']:.0e}: {g3(r[metric])} ({pct(r[metric], base[metric])}) in "
                        f"{seconds(r['wall_seconds'])} ({pct(r['wall_seconds'], base['wall_seconds'])})"
                    )
                else:
                    parts.append(f"{r['ppe_rtol']:.0e}: {r['status']}")
            out.append(
                f"- PPE tolerance at dx = {base['dx_label']} (default {BASE_RTOL:.0e}: {g3(base[metric])} in "
                f"{seconds(base['wall_seconds'])}): " + "; ".join(parts) + "."
            )
        alphas = sorted((r for r in rows if in_sweep(r, "alpha")), key=lambda r: r["alpha"])
        if len(alphas) > 1:
            parts = [
                f"{r['alpha']:g}: {g3(r[metric])} in {seconds(r['wall_seconds'])}"
                if ok(r, metric)
                else f"{r['alpha']:g}: **{r['status']}** ({short(r['error'])[:70]})"
                for r in alphas
            ]
            good_a = [r for r in alphas if ok(r, metric)]
            best = min(good_a, key=lambda r: r[metric]) if good_a else None
            tail = f"; lowest error at alpha = {best['alpha']:g}" if best else ""
            out.append(f"- alpha at dx = {base['dx_label']}: " + "; ".join(parts) + tail + ".")
        kernels = [r for r in rows if in_sweep(r, "kernel")]
        if len(kernels) > 1:
            parts = [
                f"{r['kernel']}: {g3(r[metric])} in {seconds(r['wall_seconds'])}"
                if ok(r, metric)
                else f"{r['kernel']}: **{r['status']}**"
                for r in kernels
            ]
            out.append(f"- kernel at dx = {base['dx_label']}: " + "; ".join(parts) + ".")
    return out


def headline_base(rows: list[dict], case: str) -> dict | None:
    return next(
        (
            r
            for r in rows
            if r["case"] == case and r["dim"] == 2 and in_sweep(r, "ppe_rtol") and in_sweep(r, "dx")
        ),
        None,
    )


def overall_advice(rows: list[dict]) -> list[str]:
    """Cross-case statements on the tolerance, alpha and kernel, computed from the headline errors."""
    out = []
    cases = [c for c in CASES if headline_base(rows, c) is not None]
    for sweep, key, fmt in (
        ("ppe_rtol", "ppe_rtol", "{:.0e}"),
        ("alpha", "alpha", "{:g}"),
        ("kernel", "kernel", "{}"),
    ):
        values = sorted({r[key] for r in rows if r["dim"] == 2 and in_sweep(r, sweep)}, key=str)
        if key != "kernel":
            values = sorted(values, reverse=key == "ppe_rtol")
        for value in values:
            parts = []
            for case in cases:
                base = headline_base(rows, case)
                if base[key] == value:
                    continue
                metric, _, name = CASES[case]["metrics"][0]
                r = next(
                    (r for r in rows if r["case"] == case and in_sweep(r, sweep) and r[key] == value), None
                )
                if r is None:
                    continue
                if r.get("status") != "complete":
                    parts.append(f"{case} **{r['status']}** ({short(r['error'])[:60]})")
                elif ok(r, metric) and ok(base, metric):
                    parts.append(
                        f"{case} {name} {g3(base[metric])} -> {g3(r[metric])}, time "
                        f"{seconds(base['wall_seconds'])} -> {seconds(r['wall_seconds'])} "
                        f"({pct(r['wall_seconds'], base['wall_seconds'])})"
                    )
            if parts:
                out.append(f"- {sweep} = {fmt.format(value)} against the default: " + "; ".join(parts) + ".")
    return out


def summary_table(rows: list[dict]) -> list[str]:
    lines = [
        "| case | headline error | " + " | ".join(f"level {k + 1}" for k in range(4)) + " |",
        "|---|---|" + "---|" * 4,
    ]
    for case, cfg in CASES.items():
        metric, _, name = cfg["metrics"][0]
        levels = sorted(
            (r for r in rows if r["case"] == case and r["dim"] == 2 and in_sweep(r, "dx")),
            key=lambda r: -r["dx"],
        )
        if not levels:
            continue
        cells = [
            f"{r['dx_label']}: {g3(r.get(metric))}, {seconds(r.get('wall_seconds'))}"
            + ("" if r["status"] == "complete" else f" ({r['status']})")
            + (" (reference)" if case == "bridge_washout" and r.get(metric) == 0 else "")
            for r in levels
        ]
        cells += [""] * (4 - len(cells))
        lines.append(f"| {case} | {name} | " + " | ".join(cells) + " |")
    return lines


def why_spread(rows: list[dict]) -> list[str]:
    """What limits the model: the step count, and the spread of seconds per particle-step."""
    out = []
    sel = calibration_rows(rows)
    perfect = [{**r, "est_steps": r["steps"]} for r in sel]
    perfect_ratios = ratios(perfect, fit_cost_model(perfect))
    for dim in (2, 3):
        s = [r for r in sel if r["dim"] == dim]
        if len(s) < 2:
            continue
        w = worst(r["wall"] for r in perfect_ratios if r["row"]["dim"] == dim)
        big = [r for r in s if r["n_particles"] >= 2000]
        text = (
            f"- {dim}D: fitted on the steps actually taken (a perfect step count), the same model's worst "
            f"wall ratio would be {w:.2f}."
        )
        if big:
            per = [r["wall_seconds"] / (r["steps"] * mean_particles(r)) * 1e6 for r in big]
            lo, hi = big[int(np.argmin(per))], big[int(np.argmax(per))]
            text += (
                f" Over the runs of 2000 particles or more the seconds per particle-step range from "
                f"{min(per):.1f} us ({lo['id']}, {lo['ppe_iterations_mean']:.1f} PPE iterations per step) "
                f"to {max(per):.1f} us ({hi['id']}, {hi['ppe_iterations_mean']:.1f}): the PPE iterations, "
                "which the estimate predicts from the tolerance, alpha and whether the scene is at rest "
                "but not from the flow itself, and the load of the shared machine set the spread."
            )
        out.append(text)
    return ["", "What limits the model:", ""] + out + [""] if out else []


def cost_section(rows, dims, stored, calibrated: bool, stem: str, method: str) -> list[str]:
    rs = ratios(rows, dims)
    other = [m for m in FIT_METHODS if m != method][0]
    rs_other = ratios(rows, fit_cost_model(rows, other))
    lines = [
        "## Cost model",
        "",
        "Model (`engine/estimate.py`): wall = steps (step_seconds + particle_step_seconds N + "
        "iteration_seconds N_u I), memory = base_bytes + particle_bytes N_end, with N the mean count "
        "of particles over the run, N_u that of the pressure solve's unknowns (fluid and body "
        "particles; an inflow adds particles at a steady rate, up to what the domain's lattice "
        "holds: `particle_counts`) and N_end the count at t_end (what an outflow removes not "
        "counted), steps from the engine's "
        "time-step rule and I the expected CG iterations per step: I = k log10(1/rtol) (1 + q alpha) "
        "for a scene in motion, I_rest for one at rest (a level free surface, no inflow, no initial "
        "velocity, no body, no body force; warm-started, its solve has next to nothing to do). "
        "Fit (`fit_cost_model`, `fit_iterations`, `fit_log`): k and q on the runs' mean iterations, "
        "I_rest their mean at rest; then over the complete runs of both dimensions together the "
        "measured wall time divided by the estimate's steps (step_seconds and particle_step_seconds per "
        "dimension, iteration_seconds shared), and per dimension the peak resident memory against N; "
        "all on the log residuals (each run weighs by its ratio, which is what the factor-2 "
        f"target measures), by the **{method}** criterion: "
        + (
            "the largest |log(estimate/measured)| is minimised (Nelder-Mead from the robust fit), since "
            "the target is the worst ratio. "
            if method == "minimax"
            else "soft-L1 least squares with a 10% scale, so that a single odd run pulls less. "
        )
        + "Wall is the whole `run()` call, set-up included; dividing by the estimate's steps rather than "
        "the steps taken makes the estimate as computed match, absorbing the time-step rule's systematic "
        "over-count (steps column below). The stage figures are each stage's seconds over the "
        "particle-steps taken, summed over the runs that have the stage (measured, not fitted); "
        "`isph estimate` gives a scene's stages these shares of its time.",
        "",
        "Constants fitted from this CSV"
        + (" (written to `engine/data/cost_model.json` by `--calibrate`):" if calibrated else ":"),
        "",
        "| dim | step_seconds | particle_step_seconds | iteration_seconds | k | q | I_rest "
        "| base_bytes | particle_bytes | runs |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for dim, c in dims.items():
        nrun = sum(1 for r in calibration_rows(rows) if str(r["dim"]) == dim)
        lines.append(
            f"| {dim}D | {c['step_seconds']:.3g} | {c['particle_step_seconds']:.3g} | "
            f"{c['iteration_seconds']:.3g} | {c['ppe_iterations_per_decade']:.3g} | "
            f"{c['ppe_alpha_factor']:.3g} | "
            f"{c['ppe_iterations_at_rest']:.3g} | "
            f"{c['base_bytes'] / 1e6:.0f} MB | {c['particle_bytes'] / 1e3:.1f} kB | {nrun} |"
        )
    lines += ["", "Seconds per particle-step by stage:", ""]
    stages = sorted(
        {s for c in dims.values() for s in c["stage_particle_step_seconds"]},
        key=lambda s: STAGES_ORDER.index(s) if s in STAGES_ORDER else 99,
    )
    lines += ["| dim | " + " | ".join(stages) + " |", "|---|" + "---|" * len(stages)]
    for dim, c in dims.items():
        lines.append(
            f"| {dim}D | " + " | ".join(g3(c["stage_particle_step_seconds"].get(s)) for s in stages) + " |"
        )
    w_steps, w_wall, w_mem = (worst(r[k] for r in rs) for k in ("steps", "wall", "memory"))
    lines += [
        "",
        f"Worst estimate/measured ratio (either way) over the {len(rs)} complete runs: steps "
        f"**{w_steps:.2f}**, wall time **{w_wall:.2f}**, memory **{w_mem:.2f}** "
        f"(target: within a factor 2); PPE iterations per step {worst(r['iterations'] for r in rs):.2f} "
        "over the runs in motion (an intermediate figure: what matters is the wall time it feeds). The "
        f"{other} criterion would give wall "
        f"{worst(r['wall'] for r in rs_other):.2f}, memory {worst(r['memory'] for r in rs_other):.2f}.",
    ]
    if stored is not None:
        rs_stored = ratios(rows, stored.get("dims", {}))
        lines.append(
            "With the constants now in `engine/data/cost_model.json` "
            f"(source: {stored.get('source', '?')[:120]}...): wall "
            f"{worst(r['wall'] for r in rs_stored):.2f}, memory {worst(r['memory'] for r in rs_stored):.2f}."
        )
    lines += why_spread(rows)
    engine_w = worst(r["row"]["est_wall_engine"] / r["row"]["wall_seconds"] for r in rs)
    engine_m = worst(r["row"]["est_memory_engine"] / r["row"]["maxrss_bytes"] for r in rs)
    lines += [
        f"The constants the engine had while the study ran gave worst ratios wall {engine_w:.2f}, "
        f"memory {engine_m:.2f}.",
        "",
        f"![cost model ratios]({figure_link(stem, stem + '_cost.png')})",
        "",
        "| run | particles | steps est/meas | PPE it est/meas | wall est/meas (s) | ratio "
        "| memory est/meas (MB) | ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rs:
        row = r["row"]
        lines.append(
            f"| {row['id']} | {row['n_particles']} | {row['est_steps']}/{row['steps']} = {r['steps']:.2f} | "
            f"{r['est_iterations']:.1f}/{row['ppe_iterations_mean']:.1f} | "
            f"{r['est_wall']:.3g}/{row['wall_seconds']:.3g} | {r['wall']:.2f} | "
            f"{r['est_memory'] / 1e6:.0f}/{row['maxrss_bytes'] / 1e6:.0f} | {r['memory']:.2f} |"
        )
    return lines


def write_report(rows, meta: dict, dims: dict, calibrated: bool, stem: str, path: Path, method: str) -> None:
    stored = json.loads(COST_MODEL.read_text()) if COST_MODEL.exists() else None
    if calibrated and stem == "accuracy_cost":
        stored = None  # the stored constants are the ones fitted here
    lines = [
        "# Accuracy against cost",
        "",
        "Generated by `benchmarks/accuracy_cost.py` from "
        f"`benchmarks/output/{stem}.csv` (a copy: `docs/figures/{stem}.csv`; regenerate with "
        "`--from-csv`); do not edit by hand.",
        "",
        f"Study: `{meta.get('command', '?')}` on {meta.get('date', '?')}, {meta.get('runs', len(rows))} "
        f"runs in {meta.get('study_seconds', math.nan) / 60:.1f} min of wall time, one run at a time, "
        "each in its own "
        f"process; machine: {meta.get('machine', '?')}; engine {meta.get('revision', '?')}. The machine is "
        "shared with other jobs, so times carry some noise.",
        "",
    ]
    revisions = engine_versions(rows)
    if len(revisions) > 1:
        lines += [
            f"**Warning**: the engine changed during the study (revisions {', '.join(revisions)}; "
            "column `revision` of the CSV); the times of its runs are not comparable.",
            "",
        ]
    lines += [
        "Peak memory is the run's process peak resident set (VmHWM); the interpreter plus the "
        f"engine's imports alone take {meta.get('baseline_bytes', math.nan) / 1e6:.0f} MB (a process "
        "that imports and exits), shown as '(net)' subtracted in the tables.",
        "",
        "Errors (see the script's docstring for the exact definitions):",
        "",
        "- dam break: RMS of x/L between the simulated surge front and Koshizuka & Oka (1996, Nucl. Sci. "
        "Eng. 123, 421-434), `engine.validation.front_error`;",
        "- hydrostatic tank: pressure error max |p - rho0 g (H - z)| / (rho0 g H) below the top three "
        "layers at t_end (as `tests/validation/test_hydrostatic.py`), and the density drift, the largest "
        "max |rho/rho0 - 1| over interior fluid during the run;",
        "- Taylor-Green: RMS velocity error at t_end over the analytic amplitude U exp(-8 pi^2 nu t / L^2) "
        "(Taylor & Green 1937), and the largest relative error of the kinetic energy;",
        "- bridge washout (fixed girder): peak and time-mean streamwise force from the impact to t_end, "
        "relative to the finest 2D run.",
        "",
        "## Summary",
        "",
    ]
    lines += summary_table(rows)
    slope, pairs = order_fit([r for r in rows if r["case"] == "taylor_green"], "velocity_error")
    if _finite(slope):
        lines += [
            "",
            f"Taylor-Green observed order of convergence of the velocity error (least-squares slope of log "
            f"error against log dx over the dx levels): **{slope:.2f}** (level to level: "
            + ", ".join(f"{p:.2f}" for p in pairs)
            + ").",
        ]
    general = overall_advice(rows)
    if general:
        lines += [
            "",
            "## Advice: tolerance, alpha and kernel",
            "",
            "Changes of each case's headline error and wall time against the run with every default "
            f"(ppe_rtol {BASE_RTOL:.0e}, alpha {BASE_ALPHA:g}, {BASE_KERNEL}) at the sweeps' resolution:",
            "",
        ] + general
    for case, cfg in CASES.items():
        case_rows = [r for r in rows if r["case"] == case]
        if not case_rows:
            continue
        lines += ["", f"## {cfg['title']}", "", f"![{case}]({figure_link(stem, f'{stem}_{case}.png')})", ""]
        lines += advice(case, case_rows)
        if case == "taylor_green":
            s_e, p_e = order_fit(case_rows, "energy_error")
            if _finite(slope):
                lines.append(
                    f"- Observed order: velocity error {slope:.2f}, energy error {g3(s_e)} "
                    f"(level to level {', '.join(f'{p:.2f}' for p in p_e)})."
                )
        three = [r for r in case_rows if r["dim"] == 3]
        if three:
            parts = [
                f"{r['dx_label']} to t = {r['t_end']:.3g} s: "
                + ", ".join(
                    [f"{name} {g3(r.get(m))}" for m, _, name in cfg["metrics"] if _finite(r.get(m))]
                    + [
                        f"{label} {g3(r[c] / 1e6)} MN"
                        for c, label in (("peak_fx", "peak force"), ("mean_fx", "mean force"))
                        if case == "bridge_washout" and _finite(r.get(c))
                    ]
                )
                + f" in {seconds(r.get('wall_seconds'))} ({r['status']})"
                for r in three
            ]
            lines.append("- 3D runs (cost calibration; not on the Pareto front): " + "; ".join(parts) + ".")
        lines += [""] + run_table(case, case_rows)
    lines += [""] + cost_section(rows, dims, stored, calibrated, stem, method)
    path.write_text("\n".join(lines) + "\n")


def report(rows, meta: dict, stem: str, calibrate: bool, csv_path: Path, doc_path: Path, method: str) -> None:
    finish_rows(rows)
    write_csv(rows, csv_path)
    figure_dir(stem).mkdir(parents=True, exist_ok=True)
    if stem == "accuracy_cost":  # the page's data, kept beside its plots
        (FIGURES / csv_path.name).write_text(csv_path.read_text())
    for case in CASES:
        case_rows = [r for r in rows if r["case"] == case]
        if case_rows:
            plot_case(case, case_rows, figure_dir(stem) / f"{stem}_{case}.png")
    dims = fit_cost_model(rows, method)
    rs = ratios(rows, dims)
    if rs:
        plot_cost(rs, figure_dir(stem) / f"{stem}_cost.png")
    if calibrate:
        model_path = COST_MODEL if stem == "accuracy_cost" else OUTPUT / f"{stem}_cost_model.json"
        write_cost_model(dims, model_path, rows, meta, csv_path, method)
        print(f"wrote {model_path}")
    write_report(rows, meta, dims, calibrate, stem, doc_path, method)
    print(f"wrote {doc_path} and the plots {figure_dir(stem) / stem}_*.png")
    for dim, c in dims.items():
        print(f"{dim}D: " + json.dumps(c))
    for key in ("steps", "wall", "memory"):
        print(f"worst estimate/measured {key}: {worst(r[key] for r in rs):.2f}")


# --- main -----------------------------------------------------------------------------------------


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarse levels only, a few minutes")
    parser.add_argument("--from-csv", type=Path, help="regenerate plots and docs from this CSV, no runs")
    parser.add_argument("--calibrate", action="store_true", help="fit the cost model and write it")
    parser.add_argument("--fit", choices=FIT_METHODS, default="minimax", help="criterion of the cost fit")
    parser.add_argument("--cases", nargs="+", choices=list(CASES), help="only these cases")
    parser.add_argument("--plan", action="store_true", help="print the runs with their estimates and stop")
    parser.add_argument(
        "--reestimate",
        action="store_true",
        help="with --from-csv: recompute every row's estimate with the current engine/estimate.py",
    )
    parser.add_argument("--one", help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def main(argv=None) -> None:
    args = parse_args(argv)
    if args.one:
        print(json.dumps(child(json.loads(args.one))))
        return
    OUTPUT.mkdir(exist_ok=True)
    if args.from_csv:
        csv_path = args.from_csv.resolve()
        stem = csv_path.stem
        meta_path = csv_path.with_name(f"{stem}_meta.json")
        meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        rows = read_csv(csv_path)
        if args.reestimate:
            reestimate(rows)
            write_csv(rows, csv_path)
    else:
        stem = "accuracy_cost_quick" if args.quick else "accuracy_cost"
        csv_path = OUTPUT / f"{stem}.csv"
        specs = plan(args.quick, args.cases)
        if args.plan:
            from engine.estimate import estimate

            total = 0.0
            for spec in specs:
                e = estimate(make_scene(spec))
                total += e.wall_seconds
                print(
                    f"{spec['id']:<70} N {e.n_particles:>6} steps {e.steps:>5} ~{e.wall_seconds:7.1f} s "
                    f"{e.memory_bytes / 1e6:6.0f} MB"
                )
            print(f"{len(specs)} runs, about {total / 60:.1f} min by the current estimate")
            return
        command = (
            "benchmarks/accuracy_cost.py"
            + (" --quick" if args.quick else "")
            + (f" --cases {' '.join(args.cases)}" if args.cases else "")
        )
        rows = study(specs, csv_path, OUTPUT / f"{stem}_meta.json", command)
        meta = json.loads((OUTPUT / f"{stem}_meta.json").read_text())
    doc_path = DOC if stem == "accuracy_cost" else OUTPUT / f"{stem}.md"
    report(rows, meta, stem, args.calibrate, csv_path, doc_path, args.fit)


if __name__ == "__main__":
    main()
