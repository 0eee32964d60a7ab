"""Sweep of the PPE stabilization parameter alpha over the hard cases of the stability suite.

    .venv/bin/python benchmarks/stability_alpha.py [--alphas 0 0.001 0.01 0.1 1] [--cases NAME ...]
        [--include-slow] [--long-still-tank] [--stem stability_alpha]

The stabilized PPE is lap(p) = (rho0/dt) div(u*) + alpha (rho0 - rho)/dt^2 (engine/pressure.py):
alpha = 0 is plain divergence-free ISPH, alpha = 1 the density-invariant source of Shao & Lo;
the engine's default is 0.01. For every alpha and every case of tests/stability/cases.py (the
slow ones with --include-slow; the suite's 5000-step still tank with --long-still-tank), the
case runs under the suite's watch (tests/stability/harness.py: finite values, no particle in a
wall or out of the domain, density error below the case's bound, energy or speed bound, every
step) and this records:

- outcome: "stable" if the run completes and the watch's invariants hold, else
  "unstable: <reason>" (the run's error, or the first invariant that broke);
- steps, simulated time reached, max density error max |rho/rho0 - 1| over interior fluid;
- mean and max PPE iterations per step, total step retries (dt halved after a failed step);
- the energy figure (closed scenes: max KE excess over the energy released, in M g H) or the
  speed figure (inflow scenes: max speed against the bound 2 (U_in + sqrt(2 g H)));
- wall seconds of the run.

The runs go one after another in this process (no parallelism: timings stay comparable).
Writes benchmarks/output/<stem>.csv (one row per run), <stem>.md (cases x alphas table) and
<stem>.png (max density error and mean PPE iterations against alpha).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

from engine import build_preset, run

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "stability"))  # the suite's helpers are not a package

from cases import CASES, Case  # noqa: E402
from harness import ENERGY_SLACK_SCALE, Watch  # noqa: E402

OUTPUT = Path(__file__).resolve().parent / "output"
DEFAULT_ALPHAS = (0.0, 0.001, 0.01, 0.1, 1.0)

# The suite's long still tank (tests/stability/test_stability.py), not in CASES: 5000 steps
# of still water, density bound 0.05, and spurious speeds below 2% of sqrt(g H).
STILL_TANK_DEPTH = 0.6
STILL_TANK_STEPS = 5000
STILL_TANK_SPEED = 0.02


def long_still_tank():
    return build_preset("hydrostatic_tank", dx=0.02, depth=STILL_TANK_DEPTH, t_end=10.0, cfl=0.1)


LONG_STILL_TANK = Case("long_still_tank", long_still_tank, 0.05, slow=True)
RUN_KWARGS = {"long_still_tank": {"max_steps": STILL_TANK_STEPS}}

FIELDS = [
    "case",
    "alpha",
    "outcome",
    "status",
    "steps",
    "t_reached",
    "t_end",
    "max_density_error",
    "max_compression",
    "density_bound",
    "ppe_iterations_mean",
    "ppe_iterations_max",
    "retries",
    "energy_excess_mgh",
    "max_speed",
    "speed_bound",
    "energy_or_speed",
    "wall_seconds",
    "error",
]


# --- one run -------------------------------------------------------------------------------------


def with_alpha(scene, alpha: float):
    """The scene with numerics.alpha = alpha; histories every step (recording only)."""
    numerics = scene.numerics.model_copy(update={"alpha": alpha})
    output = scene.output.model_copy(update={"history_interval": None})
    return scene.model_copy(update={"numerics": numerics, "output": output})


def watched(scene, case: Case):
    """harness.watched_run, with a second observer: the largest compression max(rho/rho0 - 1)
    over the fluid. The watch's |rho/rho0 - 1| over interior fluid also counts the kernel
    deficit of particles just inside the free-surface threshold, so it never reads below
    1 - free_surface_threshold (0.1) once a free surface forms; the compression is what alpha acts on."""
    watch = Watch(scene, case.density_bound)
    peak = {"compression": 0.0}

    def progress(info: dict) -> None:
        watch(info)
        state = info["state"]
        sigma = state.sigma[state.fluid]
        if sigma.size:
            peak["compression"] = max(peak["compression"], float(sigma.max()) - 1.0)

    summary = run(scene, progress=progress, **RUN_KWARGS.get(case.name, {}))
    return summary, watch, peak["compression"]


def short_error(error: str) -> str:
    """'CFL violated at step 9, t = 0.03 s: ... ; try ...' -> 'CFL violated at step 9, t = 0.03 s'."""
    line = error.strip().splitlines()[0] if error.strip() else "failed"
    for cut in ("; ", ": ", " ("):
        line = line.split(cut)[0]
    return line


def broken_invariant(watch) -> str | None:
    """The first invariant the watch saw broken (in the order of Watch.verify), or None."""
    try:
        watch.verify()
    except AssertionError as exc:
        if watch.problems:
            return watch.problems[0]
        if watch.max_density_error > watch.density_bound:
            return f"density error {watch.max_density_error:.3g} > {watch.density_bound:g}"
        if watch.inflow_speed is None and watch.max_energy_excess > ENERGY_SLACK_SCALE:
            return f"KE excess {watch.max_energy_excess:+.3g} M g H > {ENERGY_SLACK_SCALE:g}"
        if watch.inflow_speed is not None and watch.max_speed > watch.speed_bound:
            return f"max speed {watch.max_speed:.3g} > {watch.speed_bound:.3g} m/s"
        return str(exc)[:120]
    return None


def still_tank_check(case: Case, summary, watch) -> str | None:
    """The long still tank's own criteria beyond the watch: all its steps, no spurious speed."""
    if case.name != LONG_STILL_TANK.name:
        return None
    if summary.steps < STILL_TANK_STEPS:
        return f"stopped after {summary.steps} of {STILL_TANK_STEPS} steps"
    limit = STILL_TANK_SPEED * math.sqrt(watch.g * STILL_TANK_DEPTH)
    if watch.max_speed >= limit:
        speed = watch.max_speed / math.sqrt(watch.g * STILL_TANK_DEPTH)
        return f"spurious speed {speed:.3g} sqrt(g H) >= {STILL_TANK_SPEED}"
    return None


def outcome_of(case: Case, summary, watch) -> str:
    if summary.status != "complete":
        return f"unstable: {short_error(summary.error or summary.status)}"
    reason = broken_invariant(watch) or still_tank_check(case, summary, watch)
    return f"unstable: {reason}" if reason else "stable"


def ppe_figures(history: dict) -> tuple[float, float, float]:
    """Mean and max PPE iterations per step and total retries (the row at t = 0 has no step)."""
    iterations = np.asarray(history.get("diagnostics/ppe_iterations", []), dtype=float)[1:]
    retries = np.asarray(history.get("diagnostics/retries", []), dtype=float)[1:]
    if iterations.size == 0:
        return math.nan, math.nan, float(retries.sum())
    return float(iterations.mean()), float(iterations.max()), float(retries.sum())


def energy_or_speed(watch) -> str:
    if watch.inflow_speed is None:
        return f"KE excess {watch.max_energy_excess:+.3g} M g H"
    return f"max speed {watch.max_speed:.3g} <= {watch.speed_bound:.3g} m/s"


def crashed_row(case: Case, alpha: float, t_end: float, exc: Exception, wall: float) -> dict:
    """A run that raised something other than a SimulationError (which run() reports itself)."""
    row = dict.fromkeys(FIELDS, math.nan)
    message = f"{type(exc).__name__}: {exc}"
    row.update(case=case.name, alpha=alpha, outcome=f"unstable: crashed, {short_error(message)}")
    row.update(status="crashed", steps=0, t_end=t_end, density_bound=case.density_bound)
    row.update(energy_or_speed="", wall_seconds=wall, error=message)
    return row


def run_one(case: Case, alpha: float) -> dict:
    scene = with_alpha(case.scene(), alpha)
    start = time.perf_counter()
    try:
        summary, watch, compression = watched(scene, case)
    except Exception as exc:  # keep the sweep going; the row says what happened
        return crashed_row(case, alpha, scene.t_end, exc, time.perf_counter() - start)
    mean_it, max_it, retries = ppe_figures(summary.history)
    closed = watch.inflow_speed is None
    return {
        "case": case.name,
        "alpha": alpha,
        "outcome": outcome_of(case, summary, watch),
        "status": summary.status,
        "steps": summary.steps,
        "t_reached": summary.t,
        "t_end": scene.t_end,
        "max_density_error": watch.max_density_error,
        "max_compression": compression,
        "density_bound": case.density_bound,
        "ppe_iterations_mean": mean_it,
        "ppe_iterations_max": max_it,
        "retries": retries,
        "energy_excess_mgh": watch.max_energy_excess if closed else math.nan,
        "max_speed": watch.max_speed,
        "speed_bound": math.nan if closed else watch.speed_bound,
        "energy_or_speed": energy_or_speed(watch),
        "wall_seconds": summary.wall_seconds,
        "error": summary.error or "",
    }


def progress_line(k: int, n: int, row: dict) -> str:
    return (
        f"[{k}/{n}] {row['case']}, alpha = {row['alpha']:g}: {row['outcome']}; {row['steps']} steps, "
        f"t = {row['t_reached']:.4g} of {row['t_end']:g} s, density error {row['max_density_error']:.3g} "
        f"(compression {row['max_compression']:.3g}), "
        f"PPE {row['ppe_iterations_mean']:.1f} it (max {row['ppe_iterations_max']:.0f}), "
        f"{row['retries']:.0f} retries, {row['energy_or_speed']}, {row['wall_seconds']:.1f} s"
    )


# --- outputs -------------------------------------------------------------------------------------


def write_csv(rows: list[dict], path: Path) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)


def cell(row: dict | None) -> str:
    if row is None:
        return "-"
    text = (
        f"{row['outcome']}, {row['max_density_error']:.2g}, "
        f"{row['ppe_iterations_mean']:.1f} it, {row['wall_seconds']:.0f} s"
    )
    return text.replace("|", "\\|")


def markdown_table(rows: list[dict], alphas: list[float]) -> str:
    cases = list(dict.fromkeys(r["case"] for r in rows))
    by_key = {(r["case"], r["alpha"]): r for r in rows}
    lines = [
        "Each cell: outcome, max density error max |rho/rho0 - 1|, mean PPE iterations per step, "
        "wall seconds.",
        "",
        "| case | " + " | ".join(f"alpha = {a:g}" for a in alphas) + " |",
        "|---|" + "---|" * len(alphas),
    ]
    for case in cases:
        lines.append(f"| {case} | " + " | ".join(cell(by_key.get((case, a))) for a in alphas) + " |")
    return "\n".join(lines) + "\n"


def plot_positions(alphas: list[float]) -> tuple[dict[float, float], float | None]:
    """x position of each alpha on a log axis; alpha = 0 goes a decade left of the smallest
    positive one (returned too, to mark it)."""
    positive = [a for a in alphas if a > 0]
    zero_at = (min(positive) if positive else 1.0) / 10.0
    return {a: (a if a > 0 else zero_at) for a in alphas}, (zero_at if 0.0 in alphas else None)


PANELS = (
    ("max_density_error", "max density error |rho/rho0 - 1| (the watch's)", True),
    ("max_compression", "max compression rho/rho0 - 1", True),
    ("ppe_iterations_mean", "mean PPE iterations per step", False),
)


def plot_case(axes, rows: list[dict], where: dict[float, float], colour: str, label: str) -> None:
    """One case's line on every panel: o for a stable run, x for an unstable one."""
    rows = sorted(rows, key=lambda r: r["alpha"])
    x = np.array([where[r["alpha"]] for r in rows])
    bad = np.array([r["outcome"] != "stable" for r in rows])
    for ax, (key, _, _) in zip(axes, PANELS):
        y = np.array([float(r[key]) for r in rows])
        ax.plot(x, y, "-", color=colour, alpha=0.6)
        ax.plot(x[~bad], y[~bad], "o", color=colour, label=label if ax is axes[0] else None)
        ax.plot(x[bad], y[bad], "x", color=colour, markersize=10, markeredgewidth=2.5)


def plot(rows: list[dict], alphas: list[float], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    where, zero_at = plot_positions(alphas)
    fig, axes = plt.subplots(1, len(PANELS), figsize=(17, 6))
    for k, case in enumerate(dict.fromkeys(r["case"] for r in rows)):
        plot_case(axes, [r for r in rows if r["case"] == case], where, f"C{k % 10}", case)
    for bound in sorted({float(r["density_bound"]) for r in rows}):
        axes[0].axhline(bound, color="grey", linestyle="--", linewidth=1)
        axes[0].annotate(f"bound {bound:g}", (0.01, bound), xycoords=("axes fraction", "data"), fontsize=8)
    axes[0].axhline(0.1, color="grey", linestyle=":", linewidth=1)
    axes[0].annotate(
        "1 - free-surface threshold", (0.01, 0.1), xycoords=("axes fraction", "data"), fontsize=8
    )
    for ax, (_, label, log) in zip(axes, PANELS):
        style_alpha_axis(ax, where, zero_at)
        ax.set_ylabel(label)
        if log:
            ax.set_yscale("log")
    axes[0].plot([], [], "kx", markersize=10, markeredgewidth=2.5, label="unstable")
    fig.legend(loc="lower center", ncol=5, fontsize=8)
    fig.suptitle("PPE stabilization alpha over the stability suite's hard cases")
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def style_alpha_axis(ax, where: dict[float, float], zero_at: float | None) -> None:
    ax.set_xscale("log")
    ticks = sorted(where.values())
    ax.set_xticks(ticks, [f"{a:g}" for a in sorted(where, key=where.get)])
    ax.minorticks_off()
    ax.set_xlabel("alpha (log scale; alpha = 0 at the left edge)")
    ax.set_xlim(ticks[0] / 3.0, ticks[-1] * 3.0)
    ax.grid(True, alpha=0.4)
    if zero_at is not None:
        ax.axvspan(zero_at / 3.0, zero_at * 2.0, color="0.9", zorder=0)
        ax.axvline(zero_at * 2.0, color="0.5", linestyle=":", linewidth=1)  # the axis break


# --- main ----------------------------------------------------------------------------------------


def chosen_cases(names: list[str] | None, include_slow: bool, still_tank: bool) -> list[Case]:
    known = {c.name: c for c in CASES} | {LONG_STILL_TANK.name: LONG_STILL_TANK}
    if names:
        unknown = [n for n in names if n not in known]
        if unknown:
            raise SystemExit(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(known)}")
        return [known[n] for n in names]
    cases = [c for c in CASES if include_slow or not c.slow]
    return cases + ([LONG_STILL_TANK] if still_tank else [])


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--alphas", type=float, nargs="+", default=list(DEFAULT_ALPHAS))
    parser.add_argument("--cases", nargs="+", metavar="NAME", help="cases to run (default: all fast ones)")
    parser.add_argument("--include-slow", action="store_true", help="add the cases marked slow")
    parser.add_argument("--long-still-tank", action="store_true", help="add the suite's 5000-step still tank")
    parser.add_argument("--stem", default="stability_alpha", help="name of the output files")
    args = parser.parse_args(argv)
    if any(not 0.0 <= a <= 1.0 for a in args.alphas):
        parser.error("alpha must be in [0, 1] (numerics.alpha)")
    args.alphas = sorted(set(args.alphas))
    return args


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    cases = chosen_cases(args.cases, args.include_slow, args.long_still_tank)
    OUTPUT.mkdir(exist_ok=True)
    csv_path = OUTPUT / f"{args.stem}.csv"
    runs = [(case, alpha) for case in cases for alpha in args.alphas]
    rows = []
    for k, (case, alpha) in enumerate(runs, start=1):
        rows.append(run_one(case, alpha))
        print(progress_line(k, len(runs), rows[-1]), flush=True)
        write_csv(rows, csv_path)  # as it goes: an interrupted sweep keeps what it ran
    table = markdown_table(rows, args.alphas)
    print("\n" + table)
    (OUTPUT / f"{args.stem}.md").write_text(table)
    plot(rows, args.alphas, OUTPUT / f"{args.stem}.png")
    print(f"wrote {csv_path}, {OUTPUT / (args.stem + '.md')} and {OUTPUT / (args.stem + '.png')}")


if __name__ == "__main__":
    main()
