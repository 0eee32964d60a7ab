"""The step's cost in a developed flow, not only from rest.

    .venv/bin/python benchmarks/developed_step.py [--target 100000] [--from-T 0.5] [--to-T 0.9]
        [--numerics key=value ...]

`step_cost.py` and `step_ab.py` time a few steps of the dam break from rest, where the
pressure solve needs 2-4 CG iterations and one multigrid set-up falls on a handful of
steps. This script runs the same dam break (about `--target` particles in 2D) until the
front has run out, and times the steps with T = t sqrt(2 g / L) between `--from-T` and
`--to-T` (the column has collapsed and the surge runs along the floor) as a user pays
for them: wall time between progress callbacks, history rows included. It prints the
particle-steps per second from rest (the first 6 steps) and in that window, in one run,
with the mean CG iterations of each, and saves benchmarks/output/developed_step.csv
(one row per step) and developed_step.png (seconds per step against T). `--numerics`
sets fields of the scene's numerics that the preset does not take as parameters (for
example `amg_rebuild_interval=60`), to see what they cost in this flow.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
from bench_output import OUTPUT, save_csv  # noqa: E402 (benchmarks/ is not a package)

G = 9.81
FROM_REST_STEPS = 6


def measure(target: int, from_T: float, to_T: float, numerics: dict | None = None) -> tuple[dict, list[dict]]:
    from step_cost import L, dx_for

    from engine import build_preset, load_scene, run

    time_scale = math.sqrt(L / (2.0 * G))  # t = T time_scale
    scene = build_preset("dam_break", dx=dx_for(target, 2), dim=2, t_end=to_T * time_scale)
    if numerics:
        data = scene.model_dump()
        data["numerics"].update(numerics)
        scene = load_scene(data)  # validated again: a bad field is refused by name
    rows: list[dict] = []

    def record(progress: dict) -> None:
        rows.append({"step": progress["step"], "t": progress["t"], "wall_seconds": progress["wall_seconds"]})
        if progress["step"] % 50 == 0:
            print(f"  step {progress['step']}, T = {progress['t'] / time_scale:.3f}", flush=True)

    started = time.perf_counter()
    summary = run(scene, progress=record)
    if summary.status != "complete":
        raise SystemExit(f"the run did not complete: {summary.error}")
    history = summary.history
    n = summary.n_particles
    wall = np.array([0.0] + [r["wall_seconds"] for r in rows])
    T = np.array([r["t"] for r in rows]) / time_scale
    step_seconds = np.diff(wall)
    for row, seconds, T_row in zip(rows, step_seconds, T):
        row["T"] = round(float(T_row), 5)
        row["step_seconds"] = round(float(seconds), 5)

    window = (T > from_T) & (T <= to_T)
    # history rows are samples, one step each, at the output interval
    hist_T = np.asarray(history["time"]) / time_scale
    iterations = np.asarray(history["diagnostics/ppe_iterations"])

    def mean_iterations(mask: np.ndarray) -> float:
        return float(iterations[mask].mean()) if mask.any() else float("nan")

    rest_seconds = float(step_seconds[:FROM_REST_STEPS].sum())
    window_seconds = float(step_seconds[window].sum())
    result = {
        "particles": n,
        "fluid": summary.n_fluid,
        "steps": summary.steps,
        "run_seconds": round(time.perf_counter() - started, 1),
        "numerics": {key: getattr(scene.numerics, key) for key in numerics or {}},
        "from_rest": {
            "steps": FROM_REST_STEPS,
            "seconds_per_step": round(rest_seconds / FROM_REST_STEPS, 4),
            "particle_steps_per_second": round(n * FROM_REST_STEPS / rest_seconds),
            "ppe_iterations": round(mean_iterations((hist_T > 0) & (hist_T <= T[FROM_REST_STEPS - 1])), 2),
        },
        "developed": {
            "T_range": [from_T, to_T],
            "steps": int(window.sum()),
            "seconds_per_step": round(window_seconds / window.sum(), 4),
            "particle_steps_per_second": round(n * int(window.sum()) / window_seconds),
            "ppe_iterations": round(mean_iterations((hist_T > from_T) & (hist_T <= to_T)), 2),
        },
        "stage_seconds_per_step": {k: round(v / summary.steps, 4) for k, v in summary.stage_seconds.items()},
    }
    return result, rows


def plot(rows: list[dict], result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot([r["T"] for r in rows], [r["step_seconds"] for r in rows], lw=0.6)
    lo, hi = result["developed"]["T_range"]
    window_rate = result["developed"]["particle_steps_per_second"]
    ax.axvspan(lo, hi, color="0.9", label=f"window: {window_rate:,} particle-steps/s")
    ax.axhline(250_000**-1 * result["particles"], color="C3", ls="--", lw=0.8, label="250k particle-steps/s")
    ax.set_xlabel("T = t sqrt(2g/L)")
    ax.set_ylabel("wall seconds per step")
    ax.set_title(f"2D dam break, {result['particles']:,} particles")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--target", type=int, default=100_000)
    parser.add_argument("--from-T", type=float, default=0.5)
    parser.add_argument("--to-T", type=float, default=0.9)
    parser.add_argument("--numerics", nargs="*", default=[], metavar="KEY=VALUE")
    parser.add_argument("--tag", default="", help="appended to the output files' names")
    args = parser.parse_args()
    if not 0 <= args.from_T < args.to_T:
        raise SystemExit("--from-T must be at least 0 and below --to-T")
    from engine.cli import parse_sets

    numerics = parse_sets(args.numerics, "--numerics")  # strings: the scene's models coerce them
    result, rows = measure(args.target, args.from_T, args.to_T, numerics)
    stem = "developed_step" + (f"-{args.tag}" if args.tag else "")
    save_csv(rows, f"{stem}.csv")
    (OUTPUT / f"{stem}.json").write_text(json.dumps(result, indent=2))
    plot(rows, result, OUTPUT / f"{stem}.png")
    print(json.dumps(result, indent=2))
    print(f"saved {OUTPUT / stem}.csv, .json and .png")


if __name__ == "__main__":
    main()
