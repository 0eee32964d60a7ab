"""Runs sharing the cores: two runs at once on one, two, or one and two threads each.

    .venv/bin/python benchmarks/shared_cores.py [--target 100000] [--steps 20] [--repeats 2]
        [--alone-repeats 1] [--developed-T 0.5]

The service runs `workers` jobs at once (one per core by default) and `isph sweep` runs
its cases side by side; each run's engine may use two threads (engine/workers.py). This
script runs the 2D dam break of about `--target` particles for `--steps` steps in two
processes at once: one thread in each, two in one and one in the other (a job that
started alone on two threads, joined by a second on its share), and two in each (four
threads on two cores), alternating `--repeats` times; then one run alone on one and on
two threads (`--alone-repeats` pairs, alternating which goes first). The steps are from
rest, or with `--developed-T` from a checkpoint of the same dam break at
T = t sqrt(2 g / L), made once, first (the column has collapsed and the surge runs along
the floor, where the pressure solve and the sums have most to do). Each run's seconds a
step are timed between its first and its last step's progress callback (set-up, the
store's opening and the first step left out). It prints each layout's seconds a step,
run by run, the particle-steps per second the machine delivers, and the ratios side by
side (print_ratios), and saves benchmarks/output/shared_cores[_developed].csv and .png.
engine.workers.share_of_cores and the service's dispatcher (service/worker.py) give each
job and each sweep case its share of the cores; this says whether that share is right.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
from bench_output import OUTPUT, save_csv  # noqa: E402 (benchmarks/ is not a package)

G = 9.81
AT_ONCE = ((1, 1), (2, 1), (2, 2))  # the threads of each of two runs at once
ALONE = ((1,), (2,))


def scene(target: int, checkpoint: bool = False):
    from step_cost import dx_for

    from engine import build_preset

    built = build_preset("dam_break", dx=dx_for(target, 2), t_end=10.0)
    if checkpoint:
        built = built.model_copy(
            update={"output": built.output.model_copy(update={"checkpoint_interval": 100.0})}
        )
    return built


def make_start(target: int, developed_T: float, where: Path) -> int:
    """Run the dam break to T = developed_T and stop there with a checkpoint in `where`;
    returns the step it stopped at."""
    from step_cost import L

    from engine import run
    from engine.errors import RunStopped

    t_stop = developed_T / math.sqrt(2 * G / L)

    def stop_there(report: dict) -> None:
        if report["t"] >= t_stop:
            raise RunStopped(f"developed flow reached at T = {developed_T}")

    summary = run(scene(target, checkpoint=True), out=where, progress=stop_there, overwrite=True)
    if summary.status != "stopped":
        raise RuntimeError(f"the run to the developed flow ended {summary.status}: {summary.error}")
    return summary.steps


def one_run(target: int, steps: int, threads: int, start: str | None, start_step: int) -> dict:
    """`steps` steps of the dam break on `threads` threads (in a process of its own), from
    rest or resumed from a copy of the checkpoint directory `start`."""
    from engine import run

    stamps: list[float] = []

    def clock(report: dict) -> None:
        stamps.append(time.perf_counter())

    with tempfile.TemporaryDirectory(prefix="shared_cores_") as tmp:
        if start is None:
            summary = run(scene(target), max_steps=steps, threads=threads, progress=clock)
        else:
            out = Path(tmp) / "run"
            shutil.copytree(start, out)
            summary = run(
                scene(target, checkpoint=True),
                out=out,
                resume=True,
                max_steps=start_step + steps,
                threads=threads,
                progress=clock,
            )
    if summary.status != "complete" or len(stamps) < 2:
        raise RuntimeError(f"the run ended {summary.status} after {len(stamps)} steps: {summary.error}")
    return {
        "particles": summary.n_particles,
        "threads": threads,
        "seconds_per_step": (stamps[-1] - stamps[0]) / (len(stamps) - 1),
    }


def layout(
    threads_each: tuple[int, ...], target: int, steps: int, start: str | None, start_step: int
) -> dict:
    """Runs at once, one per entry of `threads_each`, each on that many threads."""
    context = multiprocessing.get_context("spawn")
    with context.Pool(len(threads_each)) as pool:
        results = pool.starmap(one_run, [(target, steps, t, start, start_step) for t in threads_each])
    return {
        "runs": len(threads_each),
        "threads": "+".join(str(t) for t in threads_each),
        "particles": results[0]["particles"],
        "from": "rest" if start is None else f"step {start_step}",
        "seconds_per_step": ",".join(f"{r['seconds_per_step']:.4f}" for r in results),
        "machine_particle_steps_per_second": sum(r["particles"] / r["seconds_per_step"] for r in results),
    }


def print_ratios(rows: list[dict]) -> None:
    """Side by side, in the order run: the machine's particle-steps/s with a run on two
    threads beside one on one (2+1) over that with one thread each (1+1), and a run alone
    on two threads' seconds a step over one thread's."""

    def rates(label: str) -> list[float]:
        return [r["machine_particle_steps_per_second"] for r in rows if r["threads"] == label]

    beside = [a / b for a, b in zip(rates("2+1"), rates("1+1"))]
    alone = [one / two for one, two in zip(rates("1"), rates("2"))]  # time ratio: the rates' inverse
    print("2+1 over 1+1, particle-steps/s: " + ", ".join(f"{v:.3f}" for v in beside))
    print(
        "alone, 2 threads' time over 1 thread's: "
        + ", ".join(f"{v:.3f}" for v in alone)
        + (f" (median {statistics.median(alone):.3f})" if alone else "")
    )


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(r["threads"] for r in rows))
    fig, ax = plt.subplots(figsize=(6.5, 3.5))
    for k, label in enumerate(labels):
        rates = [r["machine_particle_steps_per_second"] for r in rows if r["threads"] == label]
        ax.scatter([k] * len(rates), rates, color=f"C{k}")
    ax.set_xticks(range(len(labels)), [f"threads\n{label}" for label in labels])
    ax.set_ylabel("particle-steps per second, all runs")
    ax.set_ylim(bottom=0)
    ax.set_title(f"2D dam break, {rows[0]['particles']:,} particles a run, from {rows[0]['from']}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--target", type=int, default=100_000)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--alone-repeats", type=int, default=1, help="pairs of runs alone, alternating")
    parser.add_argument("--developed-T", type=float, help="resume every run from a checkpoint at this T")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="shared_cores_start_") as tmp:
        start, start_step = None, 0
        if args.developed_T is not None:
            start = str(Path(tmp) / "start")
            t0 = time.perf_counter()
            start_step = make_start(args.target, args.developed_T, Path(start))
            seconds = time.perf_counter() - t0
            print(f"checkpoint at T = {args.developed_T} (step {start_step}) in {seconds:.0f} s")
        rows = []
        alone = [pair for k in range(args.alone_repeats) for pair in (ALONE if k % 2 == 0 else ALONE[::-1])]
        for threads_each in list(AT_ONCE) * args.repeats + alone:
            row = layout(threads_each, args.target, args.steps, start, start_step)
            rows.append(row)
            print(
                f"threads {row['threads']:>4}: {row['seconds_per_step']} s a step, "
                f"{row['machine_particle_steps_per_second']:,.0f} particle-steps/s in all",
                flush=True,
            )
    print_ratios(rows)
    name = "shared_cores" if start is None else "shared_cores_developed"
    save_csv(rows, f"{name}.csv")
    plot(rows, OUTPUT / f"{name}.png")
    print(f"saved {OUTPUT / name}.csv and .png")


if __name__ == "__main__":
    main()
