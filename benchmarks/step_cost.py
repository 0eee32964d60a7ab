"""Per-stage cost of the ISPH step on the dam break at several sizes.

    .venv/bin/python benchmarks/step_cost.py [--steps N] [--sizes 10000,40000,160000] [--no-3d]

Runs the dam-break preset for a few steps at each size (2D about 10k, 40k and 160k
particles, 3D about 50k), and prints and saves (benchmarks/output/step_cost.csv)
the seconds per step of every stage and the particle-steps per second, counted
over the stepping only (scene set-up excluded).
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path

from engine import build_preset, run

L = 0.146


def dx_for(target: int, dim: int) -> float:
    """Spacing giving about `target` particles (fluid plus walls) in the dam-break tank."""
    if dim == 2:
        # fluid 2 (L/dx)^2, walls about 3 layers round a 4L x 4L open tank: 36 L/dx
        n = (-36 + math.sqrt(36**2 + 8 * target)) / 4
    else:
        n = (target / 3.0) ** (1 / 3)  # fluid (L/dx)^3 with span L/2, walls about twice that
    return L / n


def disturbed_dam_break(target: int):
    """The 2D dam break's particles at about `target` particles, the fluid moved off its
    lattice by up to 0.1 dx (seeded), for the pair benchmarks: (dx, positions, wall mask,
    kernel)."""
    import numpy as np

    from engine.geometry import FLUID, WALL, build_particles
    from engine.kernels import Kernel

    dx = dx_for(target, 2)
    scene = build_preset("dam_break", dx=dx, dim=2)
    particles = build_particles(scene)
    fluid, wall = particles.kind == FLUID, particles.kind == WALL
    rng = np.random.default_rng(7)
    x = particles.x.copy()
    x[fluid] += rng.uniform(-0.1 * dx, 0.1 * dx, size=(int(fluid.sum()), 2))
    return dx, x, wall, Kernel(scene.numerics.kernel, 2, scene.numerics.h_factor * dx)


def measure(dim: int, target: int, steps: int) -> dict:
    dx = dx_for(target, dim)
    scene = build_preset("dam_break", dx=dx, dim=dim, t_end=10.0)
    start = time.perf_counter()
    summary = run(scene, max_steps=steps)
    total = time.perf_counter() - start
    stepping = sum(summary.stage_seconds.values())
    row = {
        "dim": dim,
        "dx": dx,
        "particles": summary.n_particles,
        "fluid": summary.n_fluid,
        "steps": summary.steps,
        "setup_seconds": round(total - stepping, 3),
        "seconds_per_step": round(stepping / summary.steps, 4),
        "particle_steps_per_second": round(summary.n_particles * summary.steps / stepping),
    }
    for name, seconds in summary.stage_seconds.items():
        row[f"{name}_s"] = round(seconds / summary.steps, 4)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--sizes", default="10000,40000,160000")
    parser.add_argument("--size-3d", type=int, default=50000)
    parser.add_argument("--no-3d", action="store_true")
    args = parser.parse_args()
    rows = [measure(2, int(s), args.steps) for s in args.sizes.split(",")]
    if not args.no_3d:
        rows.append(measure(3, args.size_3d, args.steps))
    out = Path(__file__).parent / "output"
    out.mkdir(exist_ok=True)
    keys = sorted({k for r in rows for k in r}, key=lambda k: list(rows[0]).index(k) if k in rows[0] else 99)
    with open(out / "step_cost.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    stages = [k for k in keys if k.endswith("_s") and k != "setup_seconds"]
    header = f"{'dim':>3} {'particles':>9} {'s/step':>7} {'p-steps/s':>10} " + " ".join(
        f"{k[:-2][:9]:>9}" for k in stages
    )
    print(header)
    for r in rows:
        print(
            f"{r['dim']:>3} {r['particles']:>9} {r['seconds_per_step']:>7.3f} "
            f"{r['particle_steps_per_second']:>10} " + " ".join(f"{r.get(k, 0):>9.4f}" for k in stages)
        )
    print(f"saved {out / 'step_cost.csv'}")


if __name__ == "__main__":
    main()
