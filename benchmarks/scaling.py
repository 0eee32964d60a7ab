"""How the step's cost and memory grow with the particle count.

    .venv/bin/python benchmarks/scaling.py [--sizes 10000,40000,160000,640000,1000000]
                                           [--sizes-3d 20000,80000] [--steps 6]

Each size is a dam break run for a few steps in a fresh process, which reports its
seconds per step (the stepping only, scene set-up excluded; the first step's multigrid
set-up included, as every 20th step has one) and its peak resident memory. A process
that only imports the engine gives the interpreter's baseline. Prints a table, fits
seconds per step ~ N^k over the 2D sizes, and saves benchmarks/output/scaling.csv and
scaling.png. Targets (issue 7): k <= 1.1 from 10k to 1M in 2D; at most 1.5 KB per
particle in 2D and 5 KB in 3D above the baseline; at least 250k particle-steps/s at
about 100k particles in 2D.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))
from bench_output import OUTPUT, save_csv  # noqa: E402 (benchmarks/ is not a package)


def one(dim: int, target: int, steps: int) -> dict:
    """Run in this process (called through --one): the row of one size."""
    from step_cost import dx_for

    from engine import build_preset, run

    row = {"dim": dim, "target": target}
    if target > 0:
        scene = build_preset("dam_break", dx=dx_for(target, dim), dim=dim, t_end=10.0)
        start = time.perf_counter()
        summary = run(scene, max_steps=steps)
        stepping = sum(summary.stage_seconds.values())
        row.update(
            particles=summary.n_particles,
            steps=summary.steps,
            setup_seconds=time.perf_counter() - start - stepping,
            seconds_per_step=stepping / summary.steps,
            particle_steps_per_second=summary.n_particles * summary.steps / stepping,
        )
    else:
        import engine  # noqa: F401  (the baseline: interpreter and imports)
    from engine.memory import peak_resident_bytes

    row["peak_rss_bytes"] = peak_resident_bytes()
    return row


def measure(dim: int, target: int, steps: int) -> dict:
    done = subprocess.run(
        [sys.executable, __file__, "--one", json.dumps([dim, target, steps])],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def fit_exponent(n: np.ndarray, seconds: np.ndarray) -> float:
    """k of the least-squares fit log(seconds) = k log(N) + c."""
    return float(np.polyfit(np.log(n), np.log(seconds), 1)[0])


def plot(rows: list[dict], exponent: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_time, ax_mem) = plt.subplots(1, 2, figsize=(11, 4.2))
    for dim, marker in ((2, "o"), (3, "s")):
        sel = [r for r in rows if r["dim"] == dim]
        if not sel:
            continue
        n = np.array([r["particles"] for r in sel], dtype=float)
        ax_time.loglog(n, [r["seconds_per_step"] for r in sel], marker + "-", label=f"{dim}D")
        ax_mem.semilogx(n, [r["bytes_per_particle"] / 1e3 for r in sel], marker + "-", label=f"{dim}D")
    two = [r for r in rows if r["dim"] == 2]
    if two:
        n0, s0 = two[0]["particles"], two[0]["seconds_per_step"]
        n = np.array([r["particles"] for r in two], dtype=float)
        ax_time.loglog(n, s0 * (n / n0) ** 1.1, "k:", label="N^1.1 (target bound)")
        ax_time.loglog(n, s0 * (n / n0) ** exponent, "r--", lw=0.8, label=f"fit N^{exponent:.2f}")
    ax_time.set_xlabel("particles N")
    ax_time.set_ylabel("seconds per step")
    ax_time.legend()
    ax_time.grid(True, which="both", alpha=0.3)
    ax_mem.axhline(1.5, color="C0", ls=":", label="2D target 1.5 KB")
    ax_mem.axhline(5.0, color="C1", ls=":", label="3D target 5 KB")
    ax_mem.set_xlabel("particles N")
    ax_mem.set_ylabel("peak memory above baseline per particle (KB)")
    ax_mem.legend()
    ax_mem.grid(True, which="both", alpha=0.3)
    fig.suptitle("ISPH dam break: cost and memory against particle count")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _size(text: str) -> int:
    """A particle count of --sizes or --sizes-3d (0 would be the baseline's own row)."""
    if not text.strip().isdigit() or int(text) <= 0:
        raise ValueError(
            f"--sizes, --sizes-3d: {text!r} is not a positive particle count (leave a list empty: '')"
        )
    return int(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="10000,40000,160000,640000,1000000")
    parser.add_argument("--sizes-3d", default="20000,80000")
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        dim, target, steps = json.loads(args.one)
        print(json.dumps(one(dim, target, steps)))
        return

    try:
        plan = [(2, _size(s)) for s in args.sizes.split(",") if s] + [
            (3, _size(s)) for s in args.sizes_3d.split(",") if s
        ]
    except ValueError as exc:
        parser.error(str(exc))
    baseline = measure(2, 0, 0)["peak_rss_bytes"]
    print(f"baseline (interpreter and imports): {baseline / 1e6:.0f} MB")
    rows = []
    print(f"{'dim':>3} {'particles':>10} {'s/step':>8} {'p-steps/s':>10} {'peak MB':>8} {'KB/particle':>11}")
    for dim, target in plan:
        row = measure(dim, target, args.steps)
        row["bytes_per_particle"] = (row["peak_rss_bytes"] - baseline) / row["particles"]
        rows.append(row)
        print(
            f"{dim:>3} {row['particles']:>10} {row['seconds_per_step']:>8.3f} "
            f"{row['particle_steps_per_second']:>10.0f} {row['peak_rss_bytes'] / 1e6:>8.0f} "
            f"{row['bytes_per_particle'] / 1e3:>11.2f}",
            flush=True,
        )
    two = [r for r in rows if r["dim"] == 2]
    exponent = math.nan
    if len(two) >= 2:
        exponent = fit_exponent(
            np.array([r["particles"] for r in two], float), np.array([r["seconds_per_step"] for r in two])
        )
        print(f"2D cost ~ N^{exponent:.3f} from {two[0]['particles']} to {two[-1]['particles']} particles")
        # Marginal memory: the slope between the two largest 2D runs, free of fixed costs.
        a, b = two[-2], two[-1]
        slope = (b["peak_rss_bytes"] - a["peak_rss_bytes"]) / (b["particles"] - a["particles"])
        print(f"2D marginal memory between the two largest sizes: {slope / 1e3:.2f} KB per particle")
    save_csv(rows, "scaling.csv")
    plot(rows, exponent, OUTPUT / "scaling.png")
    print(f"saved {OUTPUT / 'scaling.csv'} and {OUTPUT / 'scaling.png'}")


if __name__ == "__main__":
    main()
