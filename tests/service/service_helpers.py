"""Shared pieces of the service tests (jobs, tokens, waiting on a job)."""

from __future__ import annotations

import time
from contextlib import contextmanager

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.settings import Settings

# A coarse 2D washout with bearings: about 50 steps, a couple of seconds in a worker.
SHORT_JOB = {"preset": "bridge_washout", "parameters": {"dx": 0.5, "girder": "bearing", "t_end": 0.3}}
# The same scene run long enough (about 15 s alone) to be caught while running; the
# girder, carried downstream, leaves the domain at t = 4.94 s.
LONG_JOB = {"preset": "bridge_washout", "parameters": {"dx": 0.5, "girder": "bearing", "t_end": 4.5}}

ALICE = "alice-token-0123456789abcdef"
BOB = "bob-token-0123456789abcdef"


@contextmanager
def client_for(settings: Settings, token: str | None = None):
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    with TestClient(create_app(settings), headers=headers) as client:
        yield client


def wait_for(client, job_id: str, predicate, timeout: float = 90.0, what: str = "") -> dict:
    """Poll GET /jobs/{id} until predicate(job) holds; fail with the last state otherwise."""
    deadline = time.monotonic() + timeout
    job = {}
    while time.monotonic() < deadline:
        job = client.get(f"/jobs/{job_id}").json()
        if predicate(job):
            return job
        time.sleep(0.1)
    pytest.fail(f"job {job_id} did not reach {what or 'the expected state'} in {timeout} s; last: {job}")


def finished(job: dict) -> bool:
    return job["status"] not in ("accepted", "running")


def running_with_rows(client, job_id: str) -> dict:
    """Wait until the job runs and its store has a few rows."""

    def ready(job):
        if job["status"] != "running" or job["step"] < 5:
            return False
        answer = client.get(f"/jobs/{job_id}/results/bodies/girder", params={"quantity": "force"})
        return answer.status_code == 200 and len(answer.json()["time"]) > 1

    return wait_for(client, job_id, ready, what="running with rows")


def wait_for_sweep(client, sweep_id: str, timeout: float = 150.0) -> dict:
    """Poll GET /sweeps/{id} until the sweep has ended; fail with its counts otherwise."""
    deadline = time.monotonic() + timeout
    sweep = {}
    while time.monotonic() < deadline:
        sweep = client.get(f"/sweeps/{sweep_id}").json()
        if sweep["status"] not in ("accepted", "running"):
            return sweep
        time.sleep(0.2)
    pytest.fail(f"sweep {sweep_id} did not end in {timeout} s; last: {sweep['counts']}")
