"""Latency of the job service's read endpoints while two simulations run beside it.

    .venv/bin/python benchmarks/service_load.py [--rate 150] [--seconds 15] [--t-end 4] [--dismiss]

Starts `isph serve` with 2 workers on a free port and a temporary data directory,
submits two 2D bridge_washout jobs (dx = 0.5 m, girder on bearings) and waits until
both run and have written their first rows. Then a second process (the load
generator, not the service's) sends an open-loop, fixed-schedule mix of
GET /jobs/{id}, GET /jobs/{id}/results/bodies/girder?quantity=force and
GET /jobs/{id}/results/diagnostics (in turn, alternating the jobs) at the offered
rate for the given duration: each request goes out at its scheduled time whether or
not earlier ones have answered, up to --max-in-flight unanswered requests; a request
due while that many wait is not sent and counts as an error, as do non-2xx answers,
transport errors and requests slower than --timeout.

Prints the offered and achieved rates, latency percentiles (p50/p90/p99/max) per
endpoint kind and overall, the errors, and whether both jobs were running through
the window; then waits for the jobs to finish (or dismisses them, with --dismiss or
after --finish-timeout) and reports their final status. Every request is saved to
benchmarks/output/service_load.csv and plotted in service_load.png; the service's
log goes to benchmarks/output/service_load_service.log. Exits 1 if there were errors
or a job was not running through the window.
"""

from __future__ import annotations

import argparse
import asyncio
import csv
import math
import multiprocessing
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from unittest import mock

import httpx
import numpy as np

from service.demo import free_port, start_service, wait_healthy

OUTPUT = Path(__file__).resolve().parent / "output"
N_JOBS = 2
KINDS = ("job", "force", "diagnostics")
PATHS = {
    "job": "/jobs/{id}",
    "force": "/jobs/{id}/results/bodies/girder?quantity=force",
    "diagnostics": "/jobs/{id}/results/diagnostics",
}
COLUMNS = ("t", "endpoint", "job", "status", "latency_ms", "lag_ms", "job_status", "error")
ACTIVE = ("accepted", "running")
NOT_SENT = "not sent"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=150.0, help="offered requests per second")
    parser.add_argument("--seconds", type=float, default=15.0, help="length of the measurement window")
    parser.add_argument("--dx", type=float, default=0.5, help="particle spacing of the two jobs, m")
    parser.add_argument(
        "--t-end", type=float, default=4.0, help="simulated seconds per job (they must outlast the window)"
    )
    parser.add_argument("--timeout", type=float, default=10.0, help="per-request timeout (whole request), s")
    parser.add_argument(
        "--max-in-flight",
        type=int,
        default=100,
        help="requests awaiting an answer at most; one due while this many wait is not sent (an error)",
    )
    parser.add_argument(
        "--dismiss", action="store_true", help="dismiss the jobs after the window instead of waiting"
    )
    parser.add_argument(
        "--finish-timeout", type=float, default=300.0, help="longest wait for the jobs to finish, s"
    )
    parser.add_argument("--out", type=Path, default=OUTPUT, help="folder for the CSV, PNG and service log")
    args = parser.parse_args(argv)
    if args.rate <= 0 or args.seconds <= 0:
        parser.error("--rate and --seconds must be positive")
    return args


# --- the service and its jobs -------------------------------------------------------


def launch(data_dir: Path, log_path: Path, workers: int) -> tuple[subprocess.Popen, str]:
    port = free_port()
    with mock.patch.dict("os.environ", {"ISPH_WORKERS": str(workers)}):
        proc = start_service(data_dir, port, log_path)
    return proc, f"http://127.0.0.1:{port}"


def stop_service(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def job_request(dx: float, t_end: float) -> dict:
    return {
        "preset": "bridge_washout",
        "parameters": {"dim": 2, "dx": dx, "girder": "bearing", "t_end": t_end},
    }


def submit_jobs(client: httpx.Client, request: dict, n: int) -> list[str]:
    ids = []
    for _ in range(n):
        answer = client.post("/jobs", json=request)
        if answer.status_code != 201:
            raise SystemExit(f"error: POST /jobs answered {answer.status_code}: {answer.text}")
        ids.append(answer.json()["id"])
    return ids


def job_state(client: httpx.Client, job_id: str) -> dict:
    return client.get(f"/jobs/{job_id}").raise_for_status().json()


def wait_running(client: httpx.Client, ids: list[str], timeout: float = 120.0) -> None:
    """Until every job is running and its girder history can be read (its store exists)."""
    deadline = time.monotonic() + timeout
    pending = set(ids)
    while pending:
        if time.monotonic() > deadline:
            raise SystemExit(f"error: jobs {sorted(pending)} did not start within {timeout:.0f} s")
        for job_id in sorted(pending):
            state = job_state(client, job_id)
            if state["status"] not in ACTIVE:
                raise SystemExit(f"error: job {job_id} ended before the window: {state['message']}")
            force = client.get(PATHS["force"].format(id=job_id))
            if state["status"] == "running" and force.status_code == 200:
                pending.discard(job_id)
        time.sleep(0.2)


def running_ids(client: httpx.Client) -> set[str]:
    listing = client.get("/jobs", params={"status": "running"}).raise_for_status().json()
    return {job["id"] for job in listing["jobs"]}


def finish_jobs(client: httpx.Client, ids: list[str], dismiss: bool, timeout: float) -> dict[str, dict]:
    """Dismiss the jobs, or wait for them to end (dismissing those still running at `timeout`)."""
    deadline = time.monotonic() + (0.0 if dismiss else timeout)
    states = {job_id: job_state(client, job_id) for job_id in ids}
    while any(s["status"] in ACTIVE for s in states.values()) and time.monotonic() < deadline:
        time.sleep(1.0)
        states = {job_id: job_state(client, job_id) for job_id in ids}
    for job_id, state in states.items():
        if state["status"] in ACTIVE:
            states[job_id] = client.delete(f"/jobs/{job_id}").raise_for_status().json()
    return states


# --- the load generator (runs in its own process) -------------------------------------


def plan(rate: float, seconds: float, ids: list[str]) -> list[tuple[float, str, str]]:
    """(offset s, endpoint kind, job id) of every request: evenly spaced, kinds and jobs in turn."""
    pairs = [(kind, job_id) for kind in KINDS for job_id in ids]
    n = int(round(rate * seconds))
    return [(i / rate, *pairs[i % len(pairs)]) for i in range(n)]


async def one_request(
    client: httpx.AsyncClient,
    gate: asyncio.Semaphore,
    t0: float,
    step: tuple[float, str, str],
    timeout: float,
) -> dict:
    """Send one request at its scheduled time (unless `gate` is full: then it is not sent)."""
    offset, kind, job_id = step
    await asyncio.sleep(max(0.0, t0 + offset - time.perf_counter()))
    sent = time.perf_counter()
    record = {"t": sent - t0, "endpoint": kind, "job": job_id, "lag_ms": 1e3 * (sent - t0 - offset)}
    record.update(status=0, latency_ms=math.nan, job_status="", error="")
    if gate.locked():
        record["error"] = NOT_SENT
        return record
    async with gate:
        try:
            async with asyncio.timeout(timeout):
                answer = await client.get(PATHS[kind].format(id=job_id))
            record["status"] = answer.status_code
            if kind == "job" and answer.is_success:
                record["job_status"] = answer.json()["status"]
        except (httpx.HTTPError, TimeoutError) as exc:
            record["error"] = type(exc).__name__
        record["latency_ms"] = 1e3 * (time.perf_counter() - sent)
    return record


async def offer_load(base_url: str, schedule: list, timeout: float, max_in_flight: int) -> list[dict]:
    limits = httpx.Limits(max_connections=max_in_flight, max_keepalive_connections=max_in_flight)
    gate = asyncio.Semaphore(max_in_flight)
    async with httpx.AsyncClient(base_url=base_url, timeout=timeout, limits=limits) as client:
        t0 = time.perf_counter() + 0.5
        tasks = [one_request(client, gate, t0, step, timeout) for step in schedule]
        return list(await asyncio.gather(*tasks))


def generate_load(
    base_url: str, schedule: list, timeout: float, max_in_flight: int
) -> tuple[list[dict], float, float]:
    """Entry point of the load-generator process: the records, and its CPU and wall seconds."""
    cpu, wall = time.process_time(), time.perf_counter()
    records = asyncio.run(offer_load(base_url, schedule, timeout, max_in_flight))
    return records, time.process_time() - cpu, time.perf_counter() - wall


def load_from_second_process(
    base_url: str, schedule: list, timeout: float, max_in_flight: int
) -> tuple[list[dict], float, float]:
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        return pool.apply(generate_load, (base_url, schedule, timeout, max_in_flight))


# --- the report --------------------------------------------------------------------------


def is_error(record: dict) -> bool:
    return not 200 <= record["status"] < 300


def percentiles(latencies: list[float]) -> tuple[float, ...]:
    values = np.asarray(latencies, dtype=float)
    return (*np.percentile(values, [50, 90, 99]), values.max()) if values.size else (math.nan,) * 4


def print_report(records: list[dict], rate: float, seconds: float, max_in_flight: int) -> None:
    sent = [r for r in records if r["error"] != NOT_SENT]
    answered = [r for r in sent if r["status"] > 0]
    end = max((r["t"] + r["latency_ms"] / 1e3 for r in sent), default=seconds)
    errors = [r for r in records if is_error(r)]
    transport = sum(1 for r in errors if r["status"] == 0 and r["error"] != NOT_SENT)
    lags = np.array([r["lag_ms"] for r in records])
    print(f"offered rate   {rate:.1f} req/s for {seconds:.1f} s ({len(records)} requests scheduled)")
    print(
        f"sent           {len(sent)} ({len(records) - len(sent)} not sent: {max_in_flight} in flight); "
        f"schedule lag p99 {np.percentile(lags, 99):.1f} ms, max {lags.max():.1f} ms"
    )
    print(f"achieved rate  {len(answered) / end:.1f} req/s ({len(answered)} answers in {end:.2f} s)")
    print(
        f"errors         {len(errors)} ({len(errors) - transport - (len(records) - len(sent))} non-2xx, "
        f"{transport} transport/timeout, {len(records) - len(sent)} not sent)"
    )
    for (kind, status, error), count in sorted(error_kinds(errors).items()):
        print(f"    {count:5d} x {kind} {status or error}")
    print(f"{'latency (ms)':14s} {'n':>6s} {'p50':>8s} {'p90':>8s} {'p99':>8s} {'max':>8s}   (sent requests)")
    for kind in (*KINDS, "all"):
        chosen = [r["latency_ms"] for r in sent if kind in ("all", r["endpoint"])]
        p50, p90, p99, top = percentiles(chosen)
        print(f"  {kind:12s} {len(chosen):6d} {p50:8.1f} {p90:8.1f} {p99:8.1f} {top:8.1f}")


def error_kinds(errors: list[dict]) -> dict[tuple[str, int, str], int]:
    counts: dict[tuple[str, int, str], int] = {}
    for r in errors:
        key = (r["endpoint"], r["status"], r["error"])
        counts[key] = counts.get(key, 0) + 1
    return counts


def report_jobs_in_window(records: list[dict], before: dict, after: dict, listed: set[str]) -> bool:
    """Print what each job did during the window; True if both ran through it."""
    through = True
    for job_id in before:
        seen = [r for r in records if r["endpoint"] == "job" and r["job"] == job_id and r["job_status"]]
        running = [r["t"] for r in seen if r["job_status"] == "running"]
        ok = len(running) == len(seen) > 0 and job_id in listed and after[job_id]["status"] == "running"
        through &= ok
        print(
            f"job {job_id[:8]}: {'running through the window' if ok else 'NOT running through the window'}"
            f" ({len(running)}/{len(seen)} polls saw it running, last at t = {max(running, default=0):.2f} s;"
            f" sim time {before[job_id]['sim_time']:.3f} -> {after[job_id]['sim_time']:.3f} s"
            f" of {after[job_id]['t_end']:.3g})"
        )
    return through


def write_csv(records: list[dict], path: Path) -> None:
    """One row per request: t is when it was sent (s after the window opened); latency empty if not sent."""
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        for r in sorted(records, key=lambda r: r["t"]):
            latency = "" if math.isnan(r["latency_ms"]) else f"{r['latency_ms']:.3f}"
            writer.writerow(
                {**r, "t": f"{r['t']:.4f}", "latency_ms": latency, "lag_ms": f"{r['lag_ms']:.3f}"}
            )


def plot(records: list[dict], title: str, path: Path) -> None:
    """Latency of every sent request over time (errors marked) and a histogram per endpoint."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sent = [r for r in records if r["error"] != NOT_SENT]
    if not sent:
        return
    latencies = np.array([r["latency_ms"] for r in sent])
    bins = np.geomspace(max(latencies.min(), 0.1), latencies.max() * 1.01, 60)
    fig, (over_time, histogram) = plt.subplots(2, 1, figsize=(9, 7))
    for kind in KINDS:
        chosen = [r for r in sent if r["endpoint"] == kind]
        ms = [r["latency_ms"] for r in chosen]
        over_time.scatter([r["t"] for r in chosen], ms, s=4, alpha=0.6, label=kind)
        histogram.hist(ms, bins=bins, histtype="step", lw=1.5, label=kind)
    failed = [r for r in sent if is_error(r)]
    if failed:
        t, ms = [r["t"] for r in failed], [r["latency_ms"] for r in failed]
        over_time.scatter(t, ms, s=30, marker="x", color="red", label="error")
    over_time.set(yscale="log", xlabel="time since the window opened (s)", ylabel="latency (ms)")
    histogram.set(xscale="log", xlabel="latency (ms)", ylabel="requests")
    for ax in (over_time, histogram):
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --- the whole benchmark --------------------------------------------------------------


def measure(client: httpx.Client, base_url: str, args: argparse.Namespace) -> tuple[list[dict], bool]:
    request = job_request(args.dx, args.t_end)
    estimate = client.post("/estimate", json=request).raise_for_status().json()
    print(
        f"each job: {estimate['n_particles']} particles, {estimate['steps']} steps, "
        f"about {estimate['wall_seconds']:.0f} s alone"
    )
    ids = submit_jobs(client, request, N_JOBS)
    wait_running(client, ids)
    before = {job_id: job_state(client, job_id) for job_id in ids}
    print(f"jobs {', '.join(i[:8] for i in ids)} running; offering load from a second process")
    schedule = plan(args.rate, args.seconds, ids)
    records, cpu, wall = load_from_second_process(base_url, schedule, args.timeout, args.max_in_flight)
    listed = running_ids(client)
    after = {job_id: job_state(client, job_id) for job_id in ids}
    print()
    print_report(records, args.rate, args.seconds, args.max_in_flight)
    print(f"load generator used {cpu:.1f} s of CPU in {wall:.1f} s (a separate process)")
    through = report_jobs_in_window(records, before, after, listed)
    finals = finish_jobs(client, ids, args.dismiss, args.finish_timeout)
    for job_id, state in finals.items():
        print(f"job {job_id[:8]} final: {state['status']} ({state['message']})")
    return records, through


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / "service_load_service.log"
    with tempfile.TemporaryDirectory(prefix="isph-load-", ignore_cleanup_errors=True) as data_dir:
        proc, base_url = launch(Path(data_dir), log_path, workers=N_JOBS)
        print(f"service on {base_url} (data in {data_dir}, log in {log_path})")
        try:
            with httpx.Client(base_url=base_url, timeout=60) as client:
                health = wait_healthy(client, proc)
                print(f"service ready: {health['workers']} workers, engine {health['version']}")
                records, through = measure(client, base_url, args)
        finally:
            stop_service(proc)
            print("service stopped")
    write_csv(records, out / "service_load.csv")
    title = (
        f"GET latency at {args.rate:.0f} req/s offered, {N_JOBS} bridge_washout jobs running (dx={args.dx})"
    )
    plot(records, title, out / "service_load.png")
    print(f"requests saved to {out / 'service_load.csv'}, plot in {out / 'service_load.png'}")
    errors = sum(1 for r in records if is_error(r))
    return 0 if through and errors == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
