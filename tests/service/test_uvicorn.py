"""The service as users run it: `isph serve` in its own process, over real HTTP."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import httpx
import pytest
from service_helpers import LONG_JOB, SHORT_JOB

from service.demo import free_port, wait_healthy
from service.worker import pid_alive


def _serve(data_dir, port, log, **settings):
    env = dict(
        os.environ,
        ISPH_DATA_DIR=str(data_dir),
        ISPH_PORT=str(port),
        ISPH_WORKERS="1",
        ISPH_HEARTBEAT_SECONDS="0.2",
        ISPH_POLL_SECONDS="0.05",
        **{f"ISPH_{name.upper()}": str(value) for name, value in settings.items()},
    )
    return subprocess.Popen(
        [sys.executable, "-m", "engine.cli", "serve"], env=env, stdout=log, stderr=subprocess.STDOUT
    )


def _wait(client, job_id, statuses, timeout=90.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = client.get(f"/jobs/{job_id}").json()
        if job["status"] in statuses:
            return job
        time.sleep(0.2)
    pytest.fail(f"job {job_id} never reached {statuses}: {job}")


def _gone(pid, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not pid_alive(pid):
            return True
        time.sleep(0.1)
    return False


def test_a_crashed_service_restarts_with_its_jobs(tmp_path):
    data = tmp_path / "data"
    port = free_port()
    with open(tmp_path / "service.log", "w") as log:
        first = _serve(data, port, log)
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as client:
                wait_healthy(client, first)
                long_id = client.post("/jobs", json=LONG_JOB).json()["id"]
                queued_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
                running = _wait(client, long_id, {"running"})
                while client.get(f"/jobs/{long_id}").json()["step"] < 5:
                    time.sleep(0.2)
                assert client.get(f"/jobs/{queued_id}").json()["status"] == "accepted"
                from service.store import JobStore

                pid = JobStore(data / "jobs.sqlite3").get(long_id).pid
                assert running["status"] == "running" and pid
        finally:
            first.send_signal(signal.SIGKILL)  # a crash: no shutdown handler runs
            first.wait(timeout=10)
        # The orphaned job process notices its service is gone, stops by itself with a
        # checkpoint and puts its job back in the queue.
        assert _gone(pid), "the orphaned job process kept running"
        from service.store import JobStore

        orphan = JobStore(data / "jobs.sqlite3").get(long_id)
        assert (
            orphan.status == "accepted"
            and "re-queued: the service that ran this job stopped" in orphan.message
        )

        second = _serve(data, port, log)
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as client:
                wait_healthy(client, second)
                done = _wait(client, queued_id, {"successful", "failed"})
                assert done["status"] == "successful", done
                resumed = _wait(client, long_id, {"successful", "failed"}, timeout=180)
                assert resumed["status"] == "successful", resumed
                assert resumed["resumes"] == 1 and resumed["resumed_from"] > 0
                rows = client.get(f"/jobs/{long_id}/results/bodies/girder", params={"quantity": "force"})
                times = rows.json()["time"]
                assert times[-1] == pytest.approx(4.5) and all(b > a for a, b in zip(times, times[1:]))
        finally:
            second.send_signal(signal.SIGINT)
            assert second.wait(timeout=30) == 0


def test_a_stopped_service_does_not_wait_for_a_client_following_events(tmp_path):
    """SIGTERM while a client follows a running job's event stream: the service cuts the
    stream after its shutdown grace, re-queues the job (which stops with a checkpoint) and
    exits, instead of waiting, no longer listening, until the job ends."""
    import threading

    data = tmp_path / "data"
    port = free_port()
    with open(tmp_path / "service.log", "w") as log:
        service = _serve(data, port, log, shutdown_grace_seconds=1)
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as client:
                wait_healthy(client, service)
                # a job that outlasts the stop by far (a fixed girder stays in the domain)
                params = LONG_JOB["parameters"] | {"girder": "fixed", "t_end": 20.0}
                request = {"preset": "bridge_washout", "parameters": params}
                job_id = client.post("/jobs", json=request).json()["id"]
                _wait(client, job_id, {"running"})
                while client.get(f"/jobs/{job_id}").json()["step"] < 5:
                    time.sleep(0.2)
            events = []

            def follow():
                try:
                    with httpx.stream(
                        "GET", f"http://127.0.0.1:{port}/jobs/{job_id}/events", timeout=60
                    ) as r:
                        for line in r.iter_lines():
                            events.append(line)
                except httpx.HTTPError:
                    pass  # the service cut the stream

            follower = threading.Thread(target=follow, daemon=True)
            follower.start()
            deadline = time.monotonic() + 10
            while not events and time.monotonic() < deadline:
                time.sleep(0.1)
            assert events, "the event stream sent nothing"
            stopped = time.monotonic()
            service.send_signal(signal.SIGTERM)
            # uvicorn re-raises the signal once it has shut down
            assert service.wait(timeout=40) in (0, -signal.SIGTERM)
            # the shutdown grace (1 s here), the dispatcher's turn and the job's clean stop
            assert time.monotonic() - stopped < 30
        finally:
            if service.poll() is None:
                service.kill()
                service.wait(timeout=10)
    from engine.checkpoint import saved_time
    from service.store import JobStore

    job = JobStore(data / "jobs.sqlite3").get(job_id)
    assert job.status == "accepted" and "re-queued: the service was stopped" in job.message, job
    assert saved_time(data / "jobs" / job_id) is not None
    # uvicorn's lines carry the time, as the service's own do
    import re

    lines = (tmp_path / "service.log").read_text().splitlines()
    stamp = r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} "
    access = [line for line in lines if '"GET /health HTTP/1.1" 200' in line]
    assert access and all(re.match(stamp, line) for line in access), access[:2]
    assert any(re.match(stamp + r"INFO: +Shutting down", line) for line in lines), lines


def test_a_second_service_on_the_same_data_dir_is_refused(tmp_path):
    """Two services with local workers on one data directory both ran its jobs (three at
    once on two cores in a review, each sized for its own service's share); the second is
    refused, naming the first, and the directory is free again once the first is gone,
    however it went (SIGKILL included: its orphaned job processes do not hold it)."""
    data = tmp_path / "data"
    port = free_port()
    with open(tmp_path / "service.log", "w") as log:
        first = _serve(data, port, log)
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as client:
                wait_healthy(client, first)
                job_id = client.post("/jobs", json=LONG_JOB).json()["id"]
                _wait(client, job_id, {"running"})
                second = subprocess.run(
                    [sys.executable, "-m", "engine.cli", "serve"],
                    env=dict(
                        os.environ, ISPH_DATA_DIR=str(data), ISPH_PORT=str(free_port()), ISPH_WORKERS="1"
                    ),
                    capture_output=True,
                    text=True,
                    timeout=60,
                )
                assert second.returncode != 0
                assert "is in use by another service" in second.stderr and f"pid {first.pid}" in second.stderr
                assert client.get("/health").json()["status"] == "ok"  # the first goes on
        finally:
            first.send_signal(signal.SIGKILL)
            first.wait(timeout=10)
        third = _serve(data, port, log)  # while the orphaned job process may still be stopping
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30) as client:
                assert wait_healthy(client, third)["status"] == "ok"
        finally:
            third.send_signal(signal.SIGINT)
            assert third.wait(timeout=30) == 0
