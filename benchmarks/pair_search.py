"""The pair search in one thread and in two, side by side on the same particles.

    .venv/bin/python benchmarks/pair_search.py [--sizes 10000,100000,1000000] [--repeats 9]

For each size, builds the 2D dam break (about that many particles, fluid and walls),
disturbs the fluid lattice by 0.1 dx (a lattice is the search's easiest case) and times
`engine.neighbours.PairSearch.pairs` with `threads=1` and `threads=2`, alternating, so
that the machine's load falls on both alike. Prints the medians and their ratio, and
saves benchmarks/output/pair_search.csv and pair_search.png. The two threads only pay
where the process has a second core to itself: the ratio says what it does on this one.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
from bench_output import OUTPUT, save_csv  # noqa: E402 (benchmarks/ is not a package)


def measure(target: int, repeats: int) -> dict:
    from step_cost import disturbed_dam_break

    from engine.neighbours import PairSearch
    from engine.workers import Workers, available_cores

    _, x, wall, kernel = disturbed_dam_break(target)
    cutoff = kernel.support
    # split_min=0: the two slabs at every size, to show where they pay (the engine splits from 50k)
    searches = {threads: PairSearch(cutoff, workers=Workers(threads), split_min=0) for threads in (1, 2)}
    seconds: dict[int, list[float]] = {1: [], 2: []}
    counts = {threads: search.pairs(x, wall).count for threads, search in searches.items()}
    if counts[1] != counts[2]:
        raise SystemExit(f"one thread found {counts[1]} pairs, two {counts[2]}")
    for _ in range(repeats):
        for threads, search in searches.items():
            start = time.perf_counter()
            search.pairs(x, wall)
            seconds[threads].append(time.perf_counter() - start)
    one, two = float(np.median(seconds[1])), float(np.median(seconds[2]))
    return {
        "particles": x.shape[0],
        "pairs": counts[1],
        "cores": available_cores(),
        "one_thread_s": round(one, 5),
        "two_threads_s": round(two, 5),
        "ratio": round(two / one, 3),
    }


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["particles"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(n, [r["one_thread_s"] for r in rows], "o-", label="one thread")
    ax.loglog(n, [r["two_threads_s"] for r in rows], "s-", label="two threads")
    ax.set_xlabel("particles")
    ax.set_ylabel("seconds per search (median)")
    ax.set_title("pair search, 2D dam break, fluid disturbed by 0.1 dx")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,100000,1000000")
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    rows = [measure(int(size), args.repeats) for size in args.sizes.split(",")]
    save_csv(rows, "pair_search.csv")
    plot(rows, OUTPUT / "pair_search.png")
    print(f"{'particles':>10} {'pairs':>10} {'1 thread ms':>12} {'2 threads ms':>13} {'ratio':>6}")
    for r in rows:
        print(
            f"{r['particles']:>10} {r['pairs']:>10} {r['one_thread_s'] * 1e3:>12.1f} "
            f"{r['two_threads_s'] * 1e3:>13.1f} {r['ratio']:>6.2f}"
        )
    print(f"cores available: {rows[0]['cores']}; saved {OUTPUT / 'pair_search.csv'} and pair_search.png")


if __name__ == "__main__":
    main()
