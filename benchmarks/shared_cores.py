"""Runs sharing the cores: two runs at once with one thread each against two threads each.

    .venv/bin/python benchmarks/shared_cores.py [--target 100000] [--steps 20] [--repeats 2]

The service runs `workers` jobs at once (one per core by default) and `isph sweep` runs
its cases side by side; each run's engine may use two threads (engine/workers.py). This
script runs the 2D dam break of about `--target` particles for `--steps` steps from rest
in two processes at once, first with `threads=1` in each then with `threads=2` (four
threads on two cores), alternating `--repeats` times, and, for reference, one run alone
with one and with two threads. It prints each layout's seconds per step (the mean of the
runs at once) and the particle-steps per second the machine delivers, and saves
benchmarks/output/shared_cores.csv and shared_cores.png.
engine.workers.share_of_cores gives each of the service's jobs and each sweep case its
share of the cores; this says whether that share is the right default.
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
from bench_output import OUTPUT, save_csv  # noqa: E402 (benchmarks/ is not a package)


def one_run(target: int, steps: int, threads: int) -> dict:
    """The dam break's first `steps` steps on `threads` threads (in a process of its own)."""
    from step_cost import dx_for

    from engine import build_preset, run

    summary = run(
        build_preset("dam_break", dx=dx_for(target, 2), t_end=10.0), max_steps=steps, threads=threads
    )
    if summary.status != "complete":
        raise RuntimeError(f"the run failed: {summary.error}")
    return {"particles": summary.n_particles, "steps": summary.steps, "wall_seconds": summary.wall_seconds}


def layout(runs: int, threads: int, target: int, steps: int) -> dict:
    """`runs` runs at once, each on `threads` threads."""
    context = multiprocessing.get_context("spawn")
    with context.Pool(runs) as pool:
        results = pool.starmap(one_run, [(target, steps, threads)] * runs)
    per_step = [r["wall_seconds"] / r["steps"] for r in results]
    particles = results[0]["particles"]
    return {
        "runs": runs,
        "threads": threads,
        "particles": particles,
        "seconds_per_step": sum(per_step) / runs,
        "machine_particle_steps_per_second": sum(particles / s for s in per_step),
    }


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = sorted({(r["runs"], r["threads"]) for r in rows})
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for k, (runs, threads) in enumerate(labels):
        rates = [
            r["machine_particle_steps_per_second"]
            for r in rows
            if (r["runs"], r["threads"]) == (runs, threads)
        ]
        ax.scatter([k] * len(rates), rates, color=f"C{k}")
    ax.set_xticks(
        range(len(labels)), [f"{runs} run(s)\n{threads} thread(s) each" for runs, threads in labels]
    )
    ax.set_ylabel("particle-steps per second, all runs")
    ax.set_ylim(bottom=0)
    ax.set_title(f"2D dam break, {rows[0]['particles']:,} particles a run")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--target", type=int, default=100_000)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    layouts = [(2, 1), (2, 2)] * args.repeats + [(1, 1), (1, 2)]
    rows = []
    for runs, threads in layouts:
        row = layout(runs, threads, args.target, args.steps)
        rows.append(row)
        print(
            f"{runs} run(s) at once, {threads} thread(s) each: {row['seconds_per_step']:.3f} s a step, "
            f"{row['machine_particle_steps_per_second']:,.0f} particle-steps/s in all",
            flush=True,
        )
    save_csv(rows, "shared_cores.csv")
    plot(rows, OUTPUT / "shared_cores.png")
    print(f"saved {OUTPUT / 'shared_cores.csv'} and .png")


if __name__ == "__main__":
    main()
