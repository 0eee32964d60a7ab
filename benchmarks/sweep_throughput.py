"""The same 8-case sweep on the local executor and on a Dask LocalCluster of 2 worker processes.

    .venv/bin/python benchmarks/sweep_throughput.py [--t-end 1.0] [--dx 0.5]

Each executor gets its own service (made by create_app, driven through its HTTP API with
the test client) and data directory; both run 2 jobs at once. Prints the wall time from
submission to the last case's end for each, and their ratio, and saves
benchmarks/output/sweep_throughput.csv and .png.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
import time
from pathlib import Path

from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings

OUTPUT = Path(__file__).resolve().parent / "output"
VELOCITIES = [6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0]


def sweep_request(dx: float, t_end: float) -> dict:
    return {
        "preset": "bridge_washout",
        "parameters": {"dx": dx, "t_end": t_end, "girder": "bearing"},
        "grid": {"inflow_velocity": VELOCITIES},
    }


def run_sweep(settings: Settings, request: dict) -> tuple[float, dict]:
    """Seconds from POST /sweeps to the end of its last case, and the final sweep."""
    with TestClient(create_app(settings)) as client:
        start = time.perf_counter()
        answer = client.post("/sweeps", json=request)
        answer.raise_for_status()
        sweep_id = answer.json()["id"]
        while (sweep := client.get(f"/sweeps/{sweep_id}").json())["status"] in ("accepted", "running"):
            time.sleep(0.2)
        return time.perf_counter() - start, sweep


def local(request: dict) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory(prefix="isph-sweep-local-") as data:
        return run_sweep(Settings(data_dir=Path(data), workers=2), request)


def dask(request: dict) -> tuple[float, dict]:
    from distributed import LocalCluster

    with tempfile.TemporaryDirectory(prefix="isph-sweep-dask-") as data:
        with LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            settings = Settings(
                data_dir=Path(data), executor="dask", scheduler_address=cluster.scheduler_address, workers=2
            )
            return run_sweep(settings, request)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dx", type=float, default=0.5, help="particle spacing, m")
    parser.add_argument("--t-end", type=float, default=1.0, help="simulated seconds per case")
    args = parser.parse_args(argv)
    request = sweep_request(args.dx, args.t_end)
    results = {}
    for name, runner in (("local", local), ("dask", dask)):
        seconds, sweep = runner(request)
        results[name] = seconds
        print(f"{name:>5}: {len(sweep['cases'])} cases {sweep['status']} in {seconds:.1f} s", flush=True)
    ratio = results["dask"] / results["local"]
    print(f"dask / local wall time: {ratio:.2f}")
    OUTPUT.mkdir(parents=True, exist_ok=True)
    with open(OUTPUT / "sweep_throughput.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["executor", "cases", "dx", "t_end", "wall_seconds"])
        for name, seconds in results.items():
            writer.writerow([name, len(VELOCITIES), args.dx, args.t_end, round(seconds, 2)])
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 3.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.bar(list(results), list(results.values()), color=["tab:blue", "tab:orange"])
    ax.set_ylabel("wall time for the sweep (s)")
    ax.set_title(f"8-case washout sweep, 2 jobs at once (dask/local = {ratio:.2f})", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUTPUT / "sweep_throughput.png", dpi=120)
    print(f"saved {OUTPUT / 'sweep_throughput.csv'} and .png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
