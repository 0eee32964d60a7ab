"""The dask executor: the same job semantics on a real Dask cluster (a LocalCluster of
worker processes), and a clear report when the scheduler cannot be reached."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
import zarr
from service_helpers import LONG_JOB, SHORT_JOB, client_for, finished, wait_for

from engine import load_scene, run
from service.store import JobStore

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module", autouse=True)
def _environment_kept():
    """distributed writes its workers' pre-spawn environment (MALLOC_TRIM_THRESHOLD_=65536,
    OMP_NUM_THREADS=1, ...) into this process's os.environ, and every later subprocess of
    the suite inherited it: under that malloc trim threshold the engine gives memory back
    and faults it in again, and test_estimate's washout run took 16-21 s against 9-11."""
    saved = dict(os.environ)
    yield
    os.environ.clear()
    os.environ.update(saved)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as local:
        yield local


@pytest.fixture
def dask_settings(make_settings, cluster):
    def make(**overrides):
        return make_settings(executor="dask", scheduler_address=cluster.scheduler_address, **overrides)

    return make


def test_a_job_runs_on_the_cluster_and_matches_the_engine(dask_settings, cluster, tmp_path):
    settings = dask_settings()
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        done = wait_for(client, job_id, finished)
        assert done["status"] == "successful", done["message"]
        force = client.get(f"/jobs/{job_id}/results/bodies/girder", params={"quantity": "force"}).json()
        scene = JobStore(settings.database).get(job_id).scene
    # The nanny's MALLOC_TRIM_THRESHOLD_ (engine.workers.undo_small_malloc_thresholds) is undone.
    with distributed.Client(cluster.scheduler_address) as dask_client:
        trims = set(dask_client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_")).values())
    log = (settings.job_dir(job_id) / "job.log").read_text()
    assert ("malloc thresholds set" in log) == (trims != {None}), (trims, log)
    run(load_scene(scene), out=tmp_path / "direct")
    direct = zarr.open_group(str(tmp_path / "direct" / "results.zarr"), mode="r")["bodies/girder/force"][:]
    np.testing.assert_array_equal(np.array(force["values"]), direct)


def test_dismissing_a_running_job_stops_its_task(dask_settings):
    with client_for(dask_settings()) as client:
        job_id = client.post("/jobs", json=LONG_JOB).json()["id"]
        wait_for(client, job_id, lambda j: j["status"] == "running" and j["step"] > 5, what="running")
        assert client.delete(f"/jobs/{job_id}").json()["status"] == "dismissed"
        store = client.app.state.services.store
        store_path = client.app.state.services.settings.job_dir(job_id) / "results.zarr"
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # the task stops itself at its next step
            attrs = dict(zarr.open_group(str(store_path), mode="r").attrs)
            if attrs["status"] == "failed" and "error" in attrs:
                break
            time.sleep(0.2)
        assert attrs["status"] == "failed" and "dismissed" in attrs.get("error", ""), attrs.get("status")
        assert store.get(job_id).status == "dismissed"
        # the cluster is free again: the next job runs
        next_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        assert wait_for(client, next_id, finished)["status"] == "successful"


def test_a_killed_dask_worker_leaves_the_job_resumed_from_its_checkpoint(dask_settings, cluster):
    settings = dask_settings()
    with client_for(settings) as client:
        params = SHORT_JOB["parameters"] | {"t_end": 1.0}
        job_id = client.post("/jobs", json={"preset": "bridge_washout", "parameters": params}).json()["id"]
        wait_for(
            client, job_id, lambda j: j["status"] == "running" and j["sim_time"] > 0.3, what="past 0.3 s"
        )
        with distributed.Client(cluster.scheduler_address, set_as_default=False) as dask:
            for pid in dask.run(os.getpid).values():
                os.kill(pid, signal.SIGKILL)  # the nanny starts a new worker; Dask runs the task again
        done = wait_for(client, job_id, finished, timeout=180)
        assert done["status"] == "successful", done["message"]
        assert done["resumed_from"] is not None and done["resumed_from"] > 0.2, done
        times = client.get(f"/jobs/{job_id}/results/diagnostics").json()["time"]
        assert times[-1] == pytest.approx(1.0) and all(b > a for a, b in zip(times, times[1:]))


def test_an_unreachable_scheduler_is_reported_and_jobs_stay_queued(make_settings):
    settings = make_settings(
        executor="dask",
        scheduler_address="tcp://127.0.0.1:9",
        scheduler_timeout=0.5,
        scheduler_retry_seconds=0.5,
    )
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        time.sleep(2.0)
        health = client.get("/health").json()
        assert health["status"] == "degraded" and health["dispatcher_alive"] is False
        assert "unreachable" in health["executor_error"] and "tcp://127.0.0.1:9" in health["executor_error"]
        assert client.get(f"/jobs/{job_id}").json()["status"] == "accepted"


def test_the_dask_executor_needs_an_address():
    from service.settings import Settings

    with pytest.raises(ValueError, match="scheduler_address"):
        Settings(executor="dask")


def test_a_sweep_on_the_cluster_matches_its_cases_stores(dask_settings):
    sweep_request = {
        "preset": "bridge_washout",
        "parameters": {"dx": 0.5, "t_end": 0.3, "girder": "bearing", "girder_front": 52.0},
        "grid": {"inflow_velocity": [7.0, 9.0, 11.0, 13.0]},
    }
    with client_for(dask_settings()) as client:
        sweep_id = client.post("/sweeps", json=sweep_request).json()["id"]
        deadline = time.monotonic() + 240
        while (sweep := client.get(f"/sweeps/{sweep_id}").json())["status"] in ("accepted", "running"):
            assert time.monotonic() < deadline, sweep["counts"]
            time.sleep(0.3)
        assert sweep["status"] == "successful", [c["message"] for c in sweep["cases"]]
        rows = sweep["summary"]["rows"]
        assert len(rows) == 4
        for row in rows:
            force = client.get(f"/jobs/{row['job_id']}/results/bodies/girder", params={"quantity": "force"})
            values = np.array(force.json()["values"], dtype=float)
            assert row["bodies"][0]["peak_force_x"] == values[:, 0].max()
        peaks = [r["bodies"][0]["peak_force_x"] for r in rows]
        assert peaks == sorted(peaks)  # a faster bore pushes harder


def test_a_task_reads_how_many_tasks_its_worker_runs_at_once():
    """The job's threads on Dask (job_threads unset) are its share of the cores among the
    worker's nthreads tasks: here 3 in a worker thread, 1 outside any worker."""
    from service.worker import _dask_tasks_at_once

    assert _dask_tasks_at_once() == 1
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=3, processes=False, dashboard_address=":0"
        ) as local,
        distributed.Client(local, set_as_default=False) as client,
    ):
        assert client.submit(_dask_tasks_at_once, pure=False).result(timeout=30) == 3
