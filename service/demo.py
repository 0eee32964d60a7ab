"""The demo: start the service, submit a coarse 2D bridge washout with bearings over
HTTP, follow its progress, print what an engineer asks first and save a plot.

    python -m service.demo [--out results/demo_service] [--dx 0.5]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np

from engine.body_figures import describe as describe_body
from engine.forces import DESIGN_WINDOW, centred_running_mean
from engine.run_quality import describe as describe_quality


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def start_service(data_dir: Path, port: int, log_path: Path) -> subprocess.Popen:
    env = dict(os.environ, ISPH_DATA_DIR=str(data_dir), ISPH_PORT=str(port), ISPH_HOST="127.0.0.1")
    log = open(log_path, "w")
    return subprocess.Popen(
        [sys.executable, "-m", "engine.cli", "serve"], env=env, stdout=log, stderr=subprocess.STDOUT
    )


def wait_healthy(client: httpx.Client, proc: subprocess.Popen, timeout: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"error: the service exited with code {proc.returncode} before it was ready")
        try:
            return client.get("/health").raise_for_status().json()
        except httpx.TransportError:
            time.sleep(0.2)
    raise SystemExit("error: the service did not answer /health within a minute")


def follow(client: httpx.Client, job_id: str) -> dict:
    """Print progress from the job's server-sent events until it ends; return the final state."""
    from tqdm import tqdm

    bar = tqdm(total=100, bar_format="{l_bar}{bar}| {n:.0f}% [{elapsed}] {postfix}")
    state: dict = {}
    with client.stream("GET", f"/jobs/{job_id}/events", timeout=None) as events:
        for line in events.iter_lines():
            if not line.startswith("data: "):
                continue
            state = json.loads(line[6:])
            bar.set_postfix_str(state["message"], refresh=False)
            bar.update(state["progress"] - bar.n)
            if state["status"] not in ("accepted", "running"):
                break
    bar.close()
    return state


def plot(force: dict, displacement: dict, release_time: float | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_f = np.array(force["time"], dtype=float)
    f = np.array(force["values"], dtype=float)
    t_d = np.array(displacement["time"], dtype=float)
    d = np.array(displacement["values"], dtype=float)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    top.plot(t_f, f[:, 0] / 1e3, lw=0.8, label="streamwise $F_x$")
    t_mean, f_mean = centred_running_mean(t_f, f[:, 0])
    top.plot(
        t_mean,
        f_mean / 1e3,
        color="C3",
        lw=1.8,
        label=f"$F_x$, {DESIGN_WINDOW:g} s running mean",
    )
    top.plot(t_f, f[:, 2] / 1e3, lw=0.8, label="vertical $F_z$")
    top.set_ylabel("fluid force on girder (kN/m)")
    bottom.plot(t_d, d[:, 0], label="$x$")
    bottom.plot(t_d, d[:, 2], label="$z$")
    bottom.set_ylabel("girder displacement (m)")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        if release_time is not None:
            ax.axvline(release_time, color="k", ls="--", lw=1, label="bearings give way")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle("2D bridge washout, 10 m/s bore, girder on bearings")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/demo_service", help="data directory and plot folder")
    parser.add_argument("--dx", type=float, default=0.5, help="particle spacing, m")
    parser.add_argument("--t-end", type=float, default=3.0, help="simulated seconds")
    args = parser.parse_args(argv)
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    port = free_port()
    print(f"starting the service on 127.0.0.1:{port} (data in {out}, log in {out / 'service.log'})")
    proc = start_service(out / "data", port, out / "service.log")
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60) as client:
            health = wait_healthy(client, proc)
            print(f"service ready: {health['workers']} worker(s), engine {health['version']}")
            request = {
                "preset": "bridge_washout",
                "parameters": {"dim": 2, "dx": args.dx, "girder": "bearing", "t_end": args.t_end},
            }
            estimate = client.post("/estimate", json=request).raise_for_status().json()
            print(
                f"estimate: {estimate['n_particles']} particles ({estimate['n_particles_end']} by t_end "
                f"with the inflow's), {estimate['steps']} steps, about {estimate['wall_seconds']:.0f} s"
            )
            for warning in estimate.get("warnings", []):
                print(f"warning: {warning}")
            answer = client.post("/jobs", json=request, headers={"Idempotency-Key": f"demo-{time.time()}"})
            answer.raise_for_status()
            job_id = answer.json()["id"]
            print(f"job {job_id} accepted at {answer.headers['location']}")
            final = follow(client, job_id)
            print(f"job {final['status']}: {final['message']}")
            if final["status"] != "successful":
                return 1
            base = f"/jobs/{job_id}/results/bodies/girder"
            force = client.get(base, params={"quantity": "force"}).raise_for_status().json()
            disp = client.get(base, params={"quantity": "displacement"}).raise_for_status().json()
            figures = (final.get("summary") or {}).get("bodies", {}).get("girder")
            if figures is None:
                print("the job's summary has no figures for the girder")
                return 1
            print(describe_body("girder", figures, 2, t_end=float(force["time"][-1])))
            if args.dx > 0.25:
                print(
                    f"  at dx = {args.dx:g} m the one-step peak changes with the solver settings; the "
                    f"{DESIGN_WINDOW:g} s mean and the impact mean are steadier (engine/forces.py, "
                    "docs/accuracy-cost.md), and a design figure needs a finer --dx"
                )
            release_time = figures["release_time"]
            quality = (final.get("summary") or {}).get("quality")
            if quality:
                print(describe_quality(quality))
            figure = out / "washout_histories.png"
            plot(force, disp, release_time, figure)
            print(f"histories plotted in {figure}")
            report = out / "report.html"
            report.write_bytes(client.get(f"/jobs/{job_id}/results/report.html").raise_for_status().content)
            print(f"the job's report (figures, quality, cost, every plot): {report}")
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
        print("service stopped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
