"""The bridge washout at two 2D resolutions and a coarse 3D one.

    .venv/bin/python benchmarks/washout.py [--dx2d 0.5,0.25] [--dx3d 0.8] [--t-end-3d 1.0] [--girder bearing]

Each case runs in its own process (so its peak memory is its own) and reports
particles, steps, wall time, particle-steps per second, peak memory, peak and mean
streamwise force on the girder after impact, release time and final displacement.
Writes benchmarks/output/washout.csv and washout.png (force and displacement histories).
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CASE = r"""
import json, sys, time
import numpy as np
from engine import build_preset, run
from engine.memory import peak_resident_bytes
params = json.loads(sys.argv[1])
out = sys.argv[2]
scene = build_preset("bridge_washout", **params)
start = time.perf_counter()
summary = run(scene, out=out, overwrite=True)
wall = time.perf_counter() - start
h = summary
from engine.results import open_store, read_series
root = open_store(out)
t = read_series(root, "time")
fx = read_series(root, "bodies/girder/force")[:, 0]
disp = read_series(root, "bodies/girder/displacement")
hit = np.flatnonzero(np.abs(fx) > 1e3)
after = fx[hit[0]:] if hit.size else np.zeros(1)
print(json.dumps({
    "status": summary.status, "error": summary.error,
    "particles": summary.n_particles, "steps": summary.steps, "t": summary.t,
    "wall_seconds": round(wall, 1),
    "particle_steps_per_second": round(summary.particle_steps_per_second),
    "peak_memory_mb": round(peak_resident_bytes() / 1e6, 1),
    "impact_time": float(t[hit[0]]) if hit.size else None,
    "peak_fx_kN": round(float(after.max()) / 1e3, 1),
    "mean_fx_kN": round(float(after.mean()) / 1e3, 1),
    "release_time": summary.release_times.get("girder"),
    "final_dx_m": round(float(disp[-1, 0]), 3), "final_dz_m": round(float(disp[-1, 2]), 3),
}))
"""


def run_case(params: dict, out: Path) -> dict:
    result = subprocess.run(
        [sys.executable, "-c", CASE, json.dumps(params), str(out)], capture_output=True, text=True
    )
    if result.returncode != 0:
        return {"status": "crashed", "error": result.stderr.strip().splitlines()[-1:]}
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dx2d", default="0.5,0.25")
    parser.add_argument("--dx3d", default="0.8")
    parser.add_argument("--t-end-3d", type=float, default=1.0)
    parser.add_argument("--girder", default="bearing")
    args = parser.parse_args()
    cases = [{"dim": 2, "dx": float(dx), "girder": args.girder} for dx in args.dx2d.split(",") if dx]
    cases += [
        {"dim": 3, "dx": float(dx), "girder": args.girder, "t_end": args.t_end_3d}
        for dx in args.dx3d.split(",")
        if dx
    ]
    out_dir = Path(__file__).parent / "output"
    out_dir.mkdir(exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        stores = []
        for k, params in enumerate(cases):
            store = Path(tmp) / f"case{k}"
            row = {**params, **run_case(params, store)}
            rows.append(row)
            stores.append(store)
            print(json.dumps(row))
        _plot(rows, stores, out_dir / "washout.png")
    keys = sorted({key for row in rows for key in row})
    with open(out_dir / "washout.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    print(f"saved {out_dir / 'washout.csv'} and washout.png")


def _plot(rows, stores, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from engine.results import open_store, read_series

    fig, (ax_f, ax_x) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for row, store in zip(rows, stores):
        try:
            root = open_store(store)
        except FileNotFoundError:
            continue
        t = read_series(root, "time")
        label = f"{row['dim']}D dx={row['dx']} m"
        unit = 1e3 if row["dim"] == 2 else 1e6
        ax_f.plot(t, read_series(root, "bodies/girder/force")[:, 0] / unit, label=label)
        ax_x.plot(t, read_series(root, "bodies/girder/displacement")[:, 0], label=label)
        if row.get("release_time"):
            ax_f.axvline(row["release_time"], ls="--", lw=0.8)
    ax_f.set_ylabel("streamwise force (kN/m in 2D, MN in 3D)")
    ax_x.set_ylabel("girder displacement x (m)")
    ax_x.set_xlabel("time (s)")
    ax_f.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
