"""The step's sums over the pairs in one thread and in two, side by side on the same pairs.

    .venv/bin/python benchmarks/pair_sums.py [--sizes 10000,30000,100000,1000000] [--repeats 7]

For each size, builds the 2D dam break (about that many particles, fluid and walls),
disturbs the fluid lattice by 0.1 dx, finds its pairs and times the sums the step makes
over them (engine.operators: kernel sum, divergence, the corrected divergence, the moment
matrix, the viscous Laplacian of the velocity, the pressure gradient) with the pairs
whole in one thread and in halves on two worker threads (operators.over_parts,
`PARTS_MIN` set to 0 here so that every size is split), alternating, so that the
machine's load falls on both alike. Prints the medians and their ratio, and saves
benchmarks/output/pair_sums.csv and pair_sums.png. The engine splits from
operators.PARTS_MIN pairs: the ratio at each size says where that pays.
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


def _sums(x: np.ndarray, volume: np.ndarray) -> dict:
    """name -> function of a pair kernel: the step's sums over the pairs."""
    from engine import operators

    rng = np.random.default_rng(11)
    u = rng.normal(size=x.shape)
    p = rng.uniform(0.0, 1e3, size=x.shape[0])

    def corrected(pk):
        correction = operators.gradient_correction(pk, volume)
        return operators.plain_and_corrected_divergence(pk, u, volume, correction)

    return {
        "kernel sum": lambda pk: operators.kernel_sum(pk, volume),
        "divergence": lambda pk: operators.divergence(pk, u, volume),
        "moment + corrected divergence": corrected,
        "Laplacian of u": lambda pk: operators.laplacian(pk, operators.laplacian_coefficients(pk, volume), u),
        "pressure gradient": lambda pk: operators.pair_gradient(pk, p.take(pk.i), p.take(pk.j), volume),
    }


def measure(target: int, repeats: int) -> list[dict]:
    from step_cost import disturbed_dam_break

    from engine import operators
    from engine.neighbours import PairSearch
    from engine.workers import Workers, available_cores

    dx, x, wall, kernel = disturbed_dam_break(target)
    pairs = PairSearch(kernel.support, workers=Workers(1)).pairs(x, wall)
    volume = np.full(x.shape[0], dx**2)
    operators.PARTS_MIN = 0  # split at every size, to show where it pays
    kernels = {1: operators.pair_kernel(pairs, kernel), 2: operators.pair_kernel(pairs, kernel, Workers(2))}
    rows = []
    for name, total in _sums(x, volume).items():
        seconds: dict[int, list[float]] = {1: [], 2: []}
        for pk in kernels.values():
            total(pk)  # first call: each part's cached pair structure
        for _ in range(repeats):
            for threads, pk in kernels.items():
                start = time.perf_counter()
                total(pk)
                seconds[threads].append(time.perf_counter() - start)
        one, two = float(np.median(seconds[1])), float(np.median(seconds[2]))
        rows.append(
            {
                "particles": x.shape[0],
                "pairs": pairs.count,
                "sum": name,
                "cores": available_cores(),
                "one_thread_s": round(one, 6),
                "two_threads_s": round(two, 6),
                "ratio": round(two / one, 3),
            }
        )
    return rows


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name in dict.fromkeys(r["sum"] for r in rows):
        mine = [r for r in rows if r["sum"] == name]
        ax.semilogx([r["pairs"] for r in mine], [r["ratio"] for r in mine], "o-", label=name)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("pairs")
    ax.set_ylabel("two threads' time / one thread's (median)")
    ax.set_title("sums over the pairs, 2D dam break, fluid disturbed by 0.1 dx")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,30000,100000,1000000")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rows = [row for size in args.sizes.split(",") for row in measure(int(size), args.repeats)]
    save_csv(rows, "pair_sums.csv")
    plot(rows, OUTPUT / "pair_sums.png")
    columns = [("particles", 10), ("pairs", 10), ("sum", 30)]
    columns += [("1 thread ms", 12), ("2 threads ms", 13), ("ratio", 6)]
    print(" ".join(f"{name:>{width}}" for name, width in columns))
    for r in rows:
        print(
            f"{r['particles']:>10} {r['pairs']:>10} {r['sum']:>30} {r['one_thread_s'] * 1e3:>12.2f} "
            f"{r['two_threads_s'] * 1e3:>13.2f} {r['ratio']:>6.2f}"
        )
    print(f"cores available: {rows[0]['cores']}; saved {OUTPUT / 'pair_sums.csv'} and pair_sums.png")


if __name__ == "__main__":
    main()
