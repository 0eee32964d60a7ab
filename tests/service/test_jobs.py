"""Jobs end to end through the HTTP API, run by real worker processes on a real SQLite file."""

from __future__ import annotations

import io
import os
import signal
import time
import zipfile

import numpy as np
import pytest
import xarray as xr
import zarr
from service_helpers import LONG_JOB, SHORT_JOB, client_for, finished, running_with_rows, wait_for

from engine import build_preset, load_scene, run
from engine.checkpoint import saved_time
from engine.workers import share_of_cores
from service.store import JobStore
from service.worker import pid_alive


def test_submit_run_succeed_histories_match_the_engine(make_settings):
    settings = make_settings()
    with client_for(settings) as client:
        answer = client.post("/jobs", json=SHORT_JOB)
        assert answer.status_code == 201, answer.text
        job = answer.json()
        assert answer.headers["location"] == f"/jobs/{job['id']}"
        assert job["status"] == "accepted" and job["estimate"]["n_particles"] > 1000
        done = wait_for(client, job["id"], finished, what="the end")
        assert done["status"] == "successful", done["message"]
        assert done["progress"] == 100 and done["sim_time"] == pytest.approx(0.3)
        assert done["started"] is not None and done["finished"] >= done["started"]
        # the summary gives the answer, not the server's folders
        assert "out" not in done["summary"]
        girder = done["summary"]["bodies"]["girder"]
        assert girder["motion"] == "bearing" and girder["release_time"] is None  # before the bore arrives
        assert [w for w in job["estimate"]["warnings"] if w.startswith("bodies[0] (girder)")]

        force = client.get(f"/jobs/{job['id']}/results/bodies/girder", params={"quantity": "force"}).json()
        assert force["units"] == "N/m" and force["components"] == ["x", "y", "z"]  # a 2D job: per metre
        assert force["status"] == "complete"
        diag = client.get(f"/jobs/{job['id']}/results/diagnostics").json()
        assert set(diag["series"]) >= {"dt", "ppe_iterations", "density_error", "kinetic_energy"}

    # The API serves exactly what the job's store holds ...
    store = settings.job_dir(job["id"]) / "results.zarr"
    stored = xr.open_zarr(store, group="bodies/girder", consolidated=False)
    # ... from a run on the job's share of the cores (one worker: both of two cores)
    assert xr.open_zarr(store, consolidated=False).attrs["threads"] == share_of_cores(1)
    np.testing.assert_array_equal(np.array(force["values"]), stored.force.values)
    assert girder["peak_force_x"] == stored.force.values[:, 0].max()
    # ... and the job's run is the engine's own run of the same scene.
    direct = run(build_preset("bridge_washout", **SHORT_JOB["parameters"]))
    np.testing.assert_allclose(np.array(force["time"]), direct.history["time"], rtol=1e-12)
    np.testing.assert_allclose(
        np.array(force["values"]), direct.history["bodies/girder/force"], rtol=1e-9, atol=1e-6
    )


def test_a_job_takes_its_share_of_the_cores_among_the_jobs_running_when_it_starts(
    make_settings, monkeypatch, caplog
):
    import logging

    import engine.workers

    # Two cores as the dispatcher sees them, whatever this machine has: the threads it
    # hands a job are then 2 alone and 1 beside another. (The jobs' own processes see the
    # real cores and then follow their share: test_a_job_follows_its_share_of_the_cores...)
    monkeypatch.setattr(engine.workers, "available_cores", lambda: 2)
    caplog.set_level(logging.INFO, logger="isph.service")
    settings = make_settings(workers=0)  # queue only: the first two jobs wait
    with client_for(settings) as client:
        together = [client.post("/jobs", json=SHORT_JOB).json()["id"] for _ in range(2)]
    with client_for(make_settings(workers=2)) as client:
        for job_id in together:  # both claimed in one turn of the dispatcher
            assert wait_for(client, job_id, finished)["status"] == "successful"
        deadline = time.monotonic() + 30  # the finished jobs' processes exit and are reaped
        while client.get("/health").json()["busy_workers"] and time.monotonic() < deadline:
            time.sleep(0.1)
        assert client.get("/health").json()["threads_per_job"] == 2  # idle: the next job is alone
        alone = client.post("/jobs", json=SHORT_JOB).json()["id"]
        assert wait_for(client, alone, finished)["status"] == "successful"
    handed = {}
    for record in caplog.records:
        words = record.getMessage().split()
        if words[:1] == ["job"] and "started" in words:
            handed[words[1]] = int(words[-2])  # "job ID started in process PID on N thread(s)"
    assert [handed[job_id] for job_id in together] == [1, 1], handed
    assert handed[alone] == 2, handed


def test_a_job_whose_row_has_ended_does_not_hold_cores_while_its_process_exits(make_settings):
    from service.worker import LocalExecutor

    settings = make_settings(workers=0)
    with client_for(settings) as client:
        client.post("/jobs", json=SHORT_JOB)
    store = JobStore(settings.database)
    executor = LocalExecutor(settings, store)
    job = store.claim_next()
    exiting = executor.context.Process(target=time.sleep, args=(30,))  # stands for the job's process
    exiting.start()
    try:
        executor.procs[job.id] = exiting
        assert executor.busy() == 1 and executor.jobs_running() == 1
        store.finish(job.id, "successful", "complete")
        assert executor.busy() == 1 and executor.jobs_running() == 0  # the next job gets both cores
    finally:
        exiting.kill()
        exiting.join()


def test_csv_time_window_store_zip_gauges_and_probes(make_settings):
    settings = make_settings()
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        assert wait_for(client, job_id, finished)["status"] == "successful"
        base = f"/jobs/{job_id}/results/bodies/girder"
        full = client.get(base, params={"quantity": "displacement"}).json()
        window = client.get(base, params={"quantity": "displacement", "t_start": 0.1, "t_end": 0.2}).json()
        assert all(0.1 <= t <= 0.2 for t in window["time"]) and 0 < len(window["time"]) < len(full["time"])

        csv = client.get(base, params={"quantity": "released", "format": "csv"})
        assert csv.headers["content-type"].startswith("text/csv")
        lines = csv.text.strip().splitlines()
        assert lines[0] == "time,released" and len(lines) == len(full["time"]) + 1

        diag_csv = client.get(f"/jobs/{job_id}/results/diagnostics", params={"format": "csv"}).text
        assert diag_csv.splitlines()[0].startswith("time,")

        archive = client.get(f"/jobs/{job_id}/results/store.zip")
        assert archive.status_code == 200 and archive.headers["content-type"] == "application/zip"
        names = zipfile.ZipFile(io.BytesIO(archive.content)).namelist()
        assert "results.zarr/zarr.json" in names and "results.zarr/bodies/girder/force/zarr.json" in names
        # a finished store's zip keeps its entity tag, and a client holding it gets 304
        again = client.get(f"/jobs/{job_id}/results/store.zip")
        assert again.headers["etag"] == archive.headers["etag"] and again.content == archive.content
        tag = archive.headers["etag"]
        held = client.get(f"/jobs/{job_id}/results/store.zip", headers={"If-None-Match": tag})
        assert held.status_code == 304 and held.headers["etag"] == tag and held.content == b""
        stale = client.get(f"/jobs/{job_id}/results/store.zip", headers={"If-None-Match": '"zip-old"'})
        assert stale.status_code == 200 and stale.content == archive.content

        # the report: one page with the job's verdict and its plots
        report = client.get(f"/jobs/{job_id}/results/report.html")
        assert report.status_code == 200 and report.headers["content-type"].startswith("text/html")
        assert (
            "<h1>bridge_washout (2D): complete</h1>" in report.text
            and "data:image/png;base64," in report.text
        )
        assert f"from job {job_id}" in report.text and str(settings.data_dir) not in report.text
        # the water level at the gauges and the pressure at the probes, as the store holds them
        links = {link["href"] for link in client.get(f"/jobs/{job_id}").json()["links"]}
        assert {f"/jobs/{job_id}/results/gauges", f"/jobs/{job_id}/results/probes"} <= links
        store = zarr.open_group(str(settings.job_dir(job_id) / "results.zarr"), mode="r")
        for kind, group, quantity, units in (
            ("gauges", "gauges", "level", "m"),
            ("probes", "probes", "pressure", "Pa"),
        ):
            stations = client.get(f"/jobs/{job_id}/results/{kind}").json()
            assert stations["quantity"] == quantity and stations["units"] == units
            assert stations["names"] == store[group][kind[:-1]].attrs["names"]
            np.testing.assert_array_equal(
                np.array(stations["values"], dtype=float), store[f"{group}/{quantity}"][:]
            )
            assert len(stations["time"]) == len(full["time"])
            lines = client.get(f"/jobs/{job_id}/results/{kind}", params={"format": "csv", "t_end": 0.1}).text
            lines = lines.strip().splitlines()
            assert lines[0] == ",".join(["time"] + [f"{quantity}_{name}" for name in stations["names"]])
            assert len(lines) - 1 == sum(t <= 0.1 for t in full["time"])


def test_histories_read_while_running_then_cancel(make_settings):
    settings = make_settings()
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=LONG_JOB).json()["id"]
        job = running_with_rows(client, job_id)
        live = client.get(f"/jobs/{job_id}/results/bodies/girder", params={"quantity": "force"}).json()
        assert live["status"] == "running" and 0 < live["time"][-1] < 6.0
        pid = JobStore(settings.database).get(job_id).pid
        assert pid is not None and job["progress"] < 100

        started = time.monotonic()
        dismissed = client.delete(f"/jobs/{job_id}")
        assert dismissed.status_code == 200 and dismissed.json()["status"] == "dismissed"

        wait_for(client, job_id, lambda _job: not pid_alive(pid), timeout=10, what="its process gone")
        assert time.monotonic() - started < 6.0
        final = client.get(f"/jobs/{job_id}").json()
        assert final["status"] == "dismissed" and "dismissed by its owner while running" in final["message"]
        # what it wrote is kept, and the store says why it stopped
        kept = client.get(f"/jobs/{job_id}/results/bodies/girder", params={"quantity": "force"}).json()
        assert len(kept["time"]) >= len(live["time"]) and kept["status"] == "failed"
        # its record follows the rows its run wrote after the dismissal, not the moment of it
        assert final["sim_time"] == pytest.approx(kept["time"][-1], rel=1e-9, abs=1e-9)
        assert f"its run stopped at t = {kept['time'][-1]:.4g} s" in final["message"], final["message"]


def test_dismissing_a_finished_job_keeps_how_it_ended(make_settings):
    with client_for(make_settings(workers=1)) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        done = wait_for(client, job_id, finished)
        assert done["status"] == "successful", done["message"]
        dismissed = client.delete(f"/jobs/{job_id}").json()
        assert dismissed["status"] == "dismissed"
        assert (
            dismissed["message"] == f"dismissed by its owner after it had ended successful: {done['message']}"
        )
        assert client.get(f"/jobs/{job_id}/results/diagnostics").status_code == 200  # results kept


def test_dismiss_a_queued_job_it_never_runs(make_settings):
    with client_for(make_settings(workers=1)) as client:
        first = client.post("/jobs", json=LONG_JOB).json()["id"]
        second = client.post("/jobs", json=SHORT_JOB).json()["id"]
        # It waits behind the first (4.5 s of simulated time, about 15 s), once that one runs.
        wait_for(client, first, lambda job: job["status"] == "running", what="running")
        queued = client.get(f"/jobs/{second}").json()
        assert queued["status"] == "accepted"
        assert queued["queue_position"] == 0 and queued["expected_start_seconds"] > 0.0
        listed = {j["id"]: j for j in client.get("/jobs").json()["jobs"]}
        assert listed[second]["queue_position"] == 0 and listed[first]["queue_position"] is None
        estimate = client.post("/estimate", json=SHORT_JOB).json()
        assert estimate["jobs_ahead"] == 2
        assert estimate["expected_wait_seconds"] == pytest.approx(
            queued["expected_start_seconds"] + queued["estimate"]["wall_seconds"], rel=0.5
        )
        assert any("would start in about" in w for w in estimate["warnings"]), estimate["warnings"]
        assert client.delete(f"/jobs/{second}").json()["status"] == "dismissed"
        client.delete(f"/jobs/{first}")
        time.sleep(1.0)
        job = client.get(f"/jobs/{second}").json()
        assert job["status"] == "dismissed" and job["started"] is None
        assert client.get(f"/jobs/{second}/results/diagnostics").status_code == 404


def _engine_histories(job_dir) -> dict:
    root = zarr.open_group(str(job_dir / "results.zarr"), mode="r")
    paths = ["time", "bodies/girder/force", "bodies/girder/displacement", "bodies/girder/released"]
    paths += [f"diagnostics/{name}" for name in ("dt", "kinetic_energy", "n_fluid", "ppe_iterations")]
    return {path: np.asarray(root[path][:]) for path in paths}


def test_killed_worker_resumes_from_its_checkpoint_to_complete_histories(make_settings, tmp_path):
    settings = make_settings()
    with client_for(settings) as client:
        job_id = client.post(
            "/jobs", json=SHORT_JOB | {"parameters": SHORT_JOB["parameters"] | {"t_end": 1.0}}
        )
        job_id = job_id.json()["id"]
        wait_for(
            client, job_id, lambda j: j["status"] == "running" and j["sim_time"] > 0.3, what="past t = 0.3"
        )
        os.kill(JobStore(settings.database).get(job_id).pid, signal.SIGKILL)
        done = wait_for(client, job_id, finished, what="the end")
        assert done["status"] == "successful", done["message"]
        assert done["resumes"] == 1 and 0 < done["resumed_from"] < done["sim_time"]
        assert "resumed from t =" in done["message"]
        scene = JobStore(settings.database).get(job_id).scene
    straight = tmp_path / "straight"
    run(load_scene(scene), out=straight)
    served, reference = _engine_histories(settings.job_dir(job_id)), _engine_histories(straight)
    for path in reference:  # no missing and no duplicated rows, and the same numbers
        np.testing.assert_array_equal(served[path], reference[path], err_msg=path)


def test_killed_worker_without_resumes_left_fails_keeping_its_rows(make_settings):
    settings = make_settings(max_resumes=0)
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=LONG_JOB).json()["id"]
        running_with_rows(client, job_id)
        # killed once it has a checkpoint, so that what fails it is the resume limit (killed
        # before its first checkpoint, it fails for having none, a message of its own)
        job_dir = settings.job_dir(job_id)
        wait_for(client, job_id, lambda _job: saved_time(job_dir) is not None, what="a checkpoint")
        before = client.get(f"/jobs/{job_id}/results/diagnostics").json()
        os.kill(JobStore(settings.database).get(job_id).pid, signal.SIGKILL)
        job = wait_for(client, job_id, finished, timeout=20, what="failed")
        assert job["status"] == "failed"
        assert "worker process ended unexpectedly" in job["message"] and "SIGKILL" in job["message"]
        assert "it was resumed 0 times" in job["message"]
        after = client.get(f"/jobs/{job_id}/results/diagnostics").json()
        assert len(after["time"]) >= len(before["time"]) > 1
        assert after["status"] == "failed"
        # the pool goes on: the next job runs
        next_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        assert wait_for(client, next_id, finished)["status"] == "successful"


def test_restart_reruns_orphaned_running_jobs_without_a_checkpoint_and_runs_queued_ones(make_settings):
    settings = make_settings(workers=0)  # queue only: nothing runs in the first life
    with client_for(settings) as client:
        queued = client.post("/jobs", json=SHORT_JOB).json()["id"]
        orphan = client.post("/jobs", json=SHORT_JOB).json()["id"]
    # The orphan was running in a service that died: its process is gone.
    store = JobStore(settings.database)
    with store._connect() as db:
        db.execute(
            "UPDATE jobs SET status = 'running', started = ?, heartbeat = ?, pid = ?, sim_time = 0.12 "
            "WHERE id = ?",
            (time.time() - 60, time.time() - 60, 2**22 + 17, orphan),
        )
    with client_for(make_settings(workers=1)) as client:
        # No checkpoint (a short job writes none until stopped): it starts again from t = 0.
        rerun = wait_for(client, orphan, lambda j: j["resumes"] == 1, timeout=10, what="re-queued")
        assert rerun["resumed_from"] == 0.0
        assert wait_for(client, queued, finished)["status"] == "successful"
        done = wait_for(client, orphan, finished)
        assert done["status"] == "successful" and done["resumes"] == 1, done["message"]
    # With no resumes left it fails, saying how it was lost and that it had no checkpoint.
    (settings.job_dir(queued) / "checkpoint.h5").unlink(missing_ok=True)
    with store._connect() as db:
        db.execute(
            "UPDATE jobs SET status = 'running', heartbeat = ?, pid = ?, sim_time = 0.12 WHERE id = ?",
            (time.time() - 60, 2**22 + 17, queued),
        )
    with client_for(make_settings(workers=1, max_resumes=0)) as client:
        failed = wait_for(client, queued, finished, timeout=10)
        assert failed["status"] == "failed" and "no live worker" in failed["message"]
        assert "t = 0.12 s" in failed["message"], failed["message"]
        assert "it was resumed 0 times and has no checkpoint" in failed["message"]


def test_idempotent_resubmission(make_settings):
    with client_for(make_settings(workers=0)) as client:
        key = {"Idempotency-Key": "washout-case-17"}
        first = client.post("/jobs", json=SHORT_JOB, headers=key)
        again = client.post("/jobs", json=SHORT_JOB, headers=key)
        assert first.status_code == 201 and again.status_code == 200
        assert again.json()["id"] == first.json()["id"]
        assert again.headers["location"] == first.headers["location"]
        assert client.get("/jobs").json()["total"] == 1
        other = dict(SHORT_JOB, parameters=dict(SHORT_JOB["parameters"], t_end=0.4))
        conflict = client.post("/jobs", json=other, headers=key)
        assert conflict.status_code == 409 and conflict.json()["field"] == "idempotency-key"
        assert client.post("/jobs", json=SHORT_JOB).json()["id"] != first.json()["id"]


def test_list_filter_and_pagination(make_settings):
    with client_for(make_settings(workers=0)) as client:
        ids = [client.post("/jobs", json=SHORT_JOB).json()["id"] for _ in range(5)]
        client.delete(f"/jobs/{ids[0]}")
        page = client.get("/jobs", params={"limit": 2}).json()
        assert page["total"] == 5 and len(page["jobs"]) == 2
        assert [link["rel"] for link in page["links"]] == ["self", "next"]
        rest = client.get("/jobs", params={"limit": 2, "offset": 4}).json()
        assert len(rest["jobs"]) == 1 and "prev" in [link["rel"] for link in rest["links"]]
        seen = {j["id"] for j in page["jobs"]} | {j["id"] for j in rest["jobs"]}
        seen |= {j["id"] for j in client.get("/jobs", params={"limit": 2, "offset": 2}).json()["jobs"]}
        assert seen == set(ids)
        accepted = client.get("/jobs", params={"status": "accepted"}).json()
        assert accepted["total"] == 4 and ids[0] not in {j["id"] for j in accepted["jobs"]}
        both = client.get("/jobs", params=[("status", "accepted"), ("status", "dismissed")]).json()
        assert both["total"] == 5


def test_events_stream_until_the_job_ends(make_settings):
    with client_for(make_settings()) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        events = []
        with client.stream("GET", f"/jobs/{job_id}/events") as stream:
            assert stream.headers["content-type"].startswith("text/event-stream")
            for line in stream.iter_lines():
                if line.startswith("event: "):
                    events.append(line.removeprefix("event: "))
        assert events[-1] == "end" and events.count("end") == 1 and len(events) >= 2
        assert client.get(f"/jobs/{job_id}").json()["status"] == "successful"


def test_a_hung_worker_is_killed_and_its_job_failed(make_settings):
    settings = make_settings(heartbeat_timeout=2.0, max_resumes=0)
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=LONG_JOB).json()["id"]
        running_with_rows(client, job_id)
        pid = JobStore(settings.database).get(job_id).pid
        os.kill(pid, signal.SIGSTOP)  # alive but silent, as a process stuck in a system call
        job = wait_for(client, job_id, finished, timeout=20, what="failed")
        assert job["status"] == "failed" and "stopped responding" in job["message"], job["message"]
        assert not pid_alive(pid)


def test_a_stopped_service_requeues_its_running_job_which_resumes_when_it_is_back(make_settings):
    settings = make_settings()
    with client_for(settings) as client:
        job_id = client.post(
            "/jobs", json=SHORT_JOB | {"parameters": SHORT_JOB["parameters"] | {"t_end": 1.0}}
        )
        job_id = job_id.json()["id"]
        wait_for(client, job_id, lambda j: j["status"] == "running" and j["sim_time"] > 0.2, what="running")
        pid = JobStore(settings.database).get(job_id).pid
    job = JobStore(settings.database).get(job_id)
    assert job.status == "accepted" and "re-queued: the service was stopped" in job.message
    assert not pid_alive(pid) and job.resumes == 0  # a planned stop does not count against the job
    with client_for(settings) as client:
        done = wait_for(client, job_id, finished)
        assert done["status"] == "successful" and done["resumed_from"] > 0.2, done


def test_plots_are_served_as_png(make_settings):
    with client_for(make_settings()) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        assert client.get(f"/jobs/{job_id}/results/plots").status_code == 404  # nothing yet
        wait_for(client, job_id, finished)
        listing = client.get(f"/jobs/{job_id}/results/plots").json()
        assert listing["plots"] == ["girder_force", "girder_motion", "gauges", "probes", "diagnostics"]
        for name in listing["plots"]:
            image = client.get(f"/jobs/{job_id}/results/plots/{name}.png")
            assert image.status_code == 200 and image.headers["content-type"] == "image/png"
            assert image.content.startswith(b"\x89PNG\r\n\x1a\n") and len(image.content) > 10_000
        unknown = client.get(f"/jobs/{job_id}/results/plots/temperature.png")
        assert unknown.status_code == 404 and "girder_force" in unknown.json()["detail"]


def test_a_worker_that_cannot_start_fails_its_job_and_requeues_the_jobs_claimed_with_it(
    make_settings, monkeypatch
):
    """Jobs claimed in one turn are spawned after all are claimed (they share the cores);
    a spawn that raises fails only its own job, and the jobs after it go back to the queue."""
    from service.worker import LocalExecutor

    settings = make_settings(workers=2)
    store = JobStore(settings.database)
    scene = build_preset("bridge_washout", dx=0.5, t_end=0.3).model_dump(mode="json")
    ids = [store.create("anonymous", scene, 0.3, f"digest-{k}")[0].id for k in range(2)]
    executor = LocalExecutor(settings, store)

    class Refusing:  # a process whose start fails as fork does at the process limit
        def __init__(self, **kwargs):
            pass

        def start(self):
            raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(executor.context, "Process", Refusing)
    executor._start_accepted()
    first, second = store.get(ids[0]), store.get(ids[1])
    assert first.status == "failed" and "could not start (BlockingIOError" in first.message, first.message
    assert "Resource temporarily unavailable" in first.message
    assert second.status == "accepted" and second.pid is None and second.started is None
    assert second.message == "queued"
    started = []
    monkeypatch.setattr(executor, "_spawn", lambda job, threads: started.append((job.id, threads)))
    executor._start_accepted()  # the next turn starts it, alone on the cores
    assert started == [(ids[1], settings.threads_per_job(1))]
    assert store.get(ids[1]).status == "running"


@pytest.mark.skipif(
    share_of_cores(2) == share_of_cores(1), reason="two jobs get as many threads each as one alone here"
)
def test_a_job_follows_its_share_of_the_cores_as_the_other_job_ends(make_settings):
    """Two jobs on two workers share the cores, one thread each; once the short one ends the
    long one, looking at the store with each report, takes both (job.log says when)."""
    settings = make_settings(workers=2)
    with client_for(settings) as client:
        long_id = client.post("/jobs", json=LONG_JOB).json()["id"]
        short_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        assert wait_for(client, short_id, finished)["status"] == "successful"
        done = wait_for(client, long_id, finished)
        assert done["status"] == "successful", done["message"]
    log = (settings.job_dir(long_id) / "job.log").read_text()
    assert "threads 1 -> 2 at step" in log and "(1 jobs running)" in log, log
    root = zarr.open_group(str(settings.job_dir(long_id) / "results.zarr"), mode="r")
    assert root.attrs["threads"] == 2


def test_the_service_log_says_how_each_job_ended(make_settings, caplog):
    """An operator reads the service's log, not each job's row: a job's end (successful,
    dismissed, failed after its worker died) is logged with its message."""
    import logging

    caplog.set_level(logging.INFO, logger="isph.service")
    settings = make_settings(max_resumes=0)
    with client_for(settings) as client:
        done_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        assert wait_for(client, done_id, finished)["status"] == "successful"
        killed_id = client.post("/jobs", json=LONG_JOB).json()["id"]
        running_with_rows(client, killed_id)
        os.kill(JobStore(settings.database).get(killed_id).pid, signal.SIGKILL)
        assert wait_for(client, killed_id, finished, timeout=20)["status"] == "failed"
        dismissed_id = client.post("/jobs", json=LONG_JOB).json()["id"]
        running_with_rows(client, dismissed_id)
        client.delete(f"/jobs/{dismissed_id}")

        def logged(job_id, status, level):
            return [
                r
                for r in caplog.records
                if r.name == "isph.service"
                and r.levelno == level
                and r.getMessage().startswith(f"job {job_id} {status}: ")
            ]

        deadline = time.monotonic() + 20  # the dismissed job's process stops within seconds
        while not logged(dismissed_id, "dismissed", logging.INFO) and time.monotonic() < deadline:
            time.sleep(0.1)
    [success] = logged(done_id, "successful", logging.INFO)
    assert success.getMessage().endswith(JobStore(settings.database).get(done_id).message)
    # and the job's own job.log says how it started and how it ended
    job_log = (settings.job_dir(done_id) / "job.log").read_text()
    assert f"job {done_id} starts at t = 0 in process" in job_log
    assert f"job {done_id} successful: complete:" in job_log
    killed_log = (settings.job_dir(killed_id) / "job.log").read_text()
    assert f"job {killed_id} starts at t = 0" in killed_log
    [failed] = logged(killed_id, "failed", logging.ERROR)
    assert "SIGKILL" in failed.getMessage() and "it was resumed 0 times" in failed.getMessage()
    assert logged(dismissed_id, "dismissed", logging.INFO)


def test_a_dispatcher_failing_its_turns_makes_health_degraded_and_logs_once(make_settings, caplog):
    """A lasting failure of the dispatcher's turn (a full disk: every write to the job
    store fails) used to log a traceback every poll, five a second, while GET /health said
    ok. Health is degraded with the reason while it lasts, the traceback logged once, and
    health is ok again once a turn goes through."""
    import logging
    import sqlite3

    caplog.set_level(logging.INFO, logger="isph.service")
    settings = make_settings()
    with client_for(settings) as client:
        executor = client.app.state.services.executor
        assert client.get("/health").json()["status"] == "ok"

        def full(*args, **kwargs):
            raise sqlite3.OperationalError("database or disk is full")

        executor._start_accepted = full  # the turn's last part: what a full disk fails
        deadline = time.monotonic() + 10
        while executor.error is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)  # some twenty failed turns at poll_seconds = 0.05
        health = client.get("/health").json()
        assert health["status"] == "degraded" and health["dispatcher_alive"] is True
        assert "database or disk is full" in health["executor_error"]
        failed = [r for r in caplog.records if r.getMessage().startswith("dispatcher iteration failed")]
        assert len(failed) == 1 and failed[0].exc_info is not None

        del executor._start_accepted  # the disk has room again
        deadline = time.monotonic() + 10
        while client.get("/health").json()["status"] != "ok" and time.monotonic() < deadline:
            time.sleep(0.05)
        health = client.get("/health").json()
        assert health["status"] == "ok" and health["executor_error"] is None
        assert any(r.getMessage().startswith("the dispatcher works again") for r in caplog.records)
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        assert wait_for(client, job_id, finished)["status"] == "successful"


def test_a_job_killed_at_a_stop_before_its_checkpoint_says_it_starts_again(make_settings):
    """A stopped service re-queues its running job saying it resumes from its checkpoint;
    one whose process does not stop within the grace period is killed, and may have
    written none: its message then says it starts again from t = 0, not from a checkpoint
    that does not exist (a review had 'resumes from its checkpoint' at t = 7.08 s with no
    checkpoint.h5 in the job's folder)."""
    settings = make_settings(checkpoint_seconds=1e6)  # no checkpoint before the stop's own
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=LONG_JOB).json()["id"]
        running_with_rows(client, job_id)
        pid = JobStore(settings.database).get(job_id).pid
        os.kill(pid, signal.SIGSTOP)  # a step that outlasts the grace: SIGTERM waits, SIGKILL does not
    job = JobStore(settings.database).get(job_id)
    assert not pid_alive(pid)
    assert saved_time(settings.job_dir(job_id)) is None
    assert job.status == "accepted" and job.resumes == 0
    assert "was killed before it wrote a checkpoint; it starts again from t = 0" in job.message, job.message
    assert job.resumed_from == 0.0
    with client_for(settings) as client:
        done = wait_for(client, job_id, finished)
        assert done["status"] == "successful", done


def test_a_job_checkpoints_by_wall_time_when_its_estimate_is_short(make_settings):
    """A job's interval comes from its estimate; on a busy machine the estimate can be
    several times short (a review measured 138 s for an estimated 12.7: no checkpoint
    before the end, all lost to a killed worker). The job also checkpoints once
    checkpoint_seconds of wall time have passed: here its own interval lies past t_end."""
    settings = make_settings(checkpoint_seconds=0.5)
    request = {
        "preset": "bridge_washout",
        "parameters": LONG_JOB["parameters"] | {"checkpoint_interval": 100.0},
    }
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=request).json()["id"]
        running_with_rows(client, job_id)
        deadline = time.monotonic() + 60
        while saved_time(settings.job_dir(job_id)) is None and time.monotonic() < deadline:
            time.sleep(0.1)
        saved = saved_time(settings.job_dir(job_id))
        job = client.get(f"/jobs/{job_id}").json()
        client.delete(f"/jobs/{job_id}")
    assert saved is not None and 0.0 < saved < 4.5, (saved, job)
