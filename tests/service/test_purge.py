"""Giving the disk back: a finished job's results removed by its owner
(DELETE /jobs/ID?purge=true), by the service's retention (ISPH_KEEP_DAYS) and by the
operator (isph purge), the job's record kept and its results answering 410."""

from __future__ import annotations

import time

from service_helpers import SHORT_JOB, client_for, finished, wait_for, wait_for_sweep

from engine.cli import main
from service.store import JobStore


def _finished_job(store: JobStore, settings, owner: str, days_ago: float) -> str:
    """A job finished `days_ago` days ago with a folder of results (one file of 1 MB)."""
    job, _ = store.create(owner, {"name": "old"}, 1.0, f"digest-{days_ago}", preset="bridge_washout")
    ended = time.time() - days_ago * 86400.0
    with store._connect() as db:
        db.execute(
            "UPDATE jobs SET status = 'successful', finished = ?, updated = ? WHERE id = ?",
            (ended, ended, job.id),
        )
    folder = settings.job_dir(job.id)
    (folder / "results.zarr").mkdir(parents=True)
    (folder / "results.zarr" / "chunk").write_bytes(b"\0" * 1_000_000)
    return job.id


def test_the_owner_purges_a_finished_job_whose_record_stays_and_whose_results_are_gone(make_settings):
    settings = make_settings(workers=1)
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        done = wait_for(client, job_id, finished)
        assert done["status"] == "successful", done["message"]
        assert client.get(f"/jobs/{job_id}/results/diagnostics").status_code == 200
        folder = settings.job_dir(job_id)
        assert (folder / "results.zarr").is_dir()

        answer = client.delete(f"/jobs/{job_id}", params={"purge": "true"})
        assert answer.status_code == 200, answer.json()
        job = answer.json()
        assert job["status"] == "successful" and job["purged"] is not None
        assert job["summary"] == done["summary"] and job["message"] == done["message"]
        assert not any(link["rel"] == "results" for link in job["links"])
        assert not folder.exists()

        for path in ("results/diagnostics", "results/bodies/girder?quantity=force", "results/store.zip"):
            gone = client.get(f"/jobs/{job_id}/{path}")
            body = gone.json()
            assert gone.status_code == 410, (path, body)
            assert body["field"] == "job_id" and "were removed at" in body["detail"], body
        # its scene is kept, to run it again
        scene = client.get(f"/jobs/{job_id}/scene")
        assert scene.status_code == 200 and scene.json()["t_end"] == SHORT_JOB["parameters"]["t_end"]
        rerun = client.post("/jobs", json={"scene": scene.json()})
        assert rerun.status_code == 201 and rerun.json()["id"] != job_id, rerun.text
        again = client.delete(f"/jobs/{job_id}", params={"purge": "true"})
        assert again.status_code == 200 and again.json()["purged"] == job["purged"]
        assert client.get(f"/jobs/{job_id}").json()["purged"] == job["purged"]


def test_a_queued_job_is_not_purged_but_refused_naming_what_to_do(make_settings):
    with client_for(make_settings(workers=0)) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        answer = client.delete(f"/jobs/{job_id}", params={"purge": "true"})
        body = answer.json()
        assert answer.status_code == 409 and body["field"] == "job_id", body
        assert "is accepted: dismiss it first" in body["detail"]
        assert client.get(f"/jobs/{job_id}").json()["status"] == "accepted"
        # dismissed, it never ran: purged, it says it has no results rather than that they went
        assert client.delete(f"/jobs/{job_id}").json()["status"] == "dismissed"
        assert client.delete(f"/jobs/{job_id}", params={"purge": "true"}).status_code == 200
        gone = client.get(f"/jobs/{job_id}/results/diagnostics").json()
        assert gone["status"] == 410 and "never ran and was purged at" in gone["detail"], gone


def test_retention_purges_at_start_the_jobs_finished_longer_ago_than_keep_days(make_settings):
    settings = make_settings(workers=0, keep_days=2.0)
    store = JobStore(settings.database)
    old = _finished_job(store, settings, "anonymous", days_ago=3.0)
    recent = _finished_job(store, settings, "anonymous", days_ago=1.0)
    with client_for(settings) as client:
        purged = wait_for(client, old, lambda job: job["purged"] is not None, timeout=10, what="purged")
        assert purged["status"] == "successful"
        assert not settings.job_dir(old).exists()
        assert client.get(f"/jobs/{recent}").json()["purged"] is None
        assert settings.job_dir(recent).is_dir()
        health = client.get("/health").json()
        assert health["keep_days"] == 2.0 and health["disk_free_bytes"] > 0


def test_isph_purge_lists_then_removes_the_old_jobs(make_settings, capsys):
    settings = make_settings(workers=0)
    store = JobStore(settings.database)
    old = _finished_job(store, settings, "alice", days_ago=10.0)
    recent = _finished_job(store, settings, "alice", days_ago=0.5)
    args = ["purge", "--older-than", "7", "--data-dir", str(settings.data_dir)]

    assert main(args + ["--dry-run"]) == 0
    out = capsys.readouterr().out
    assert f"would purge job {old} (alice, bridge_washout, successful" in out and recent not in out
    assert "would purge 1 job(s) finished more than 7 days ago: 1.0 MB" in out
    assert settings.job_dir(old).is_dir() and store.get(old).purged is None

    assert main(args) == 0
    out = capsys.readouterr().out
    assert "purged 1 job(s) finished more than 7 days ago: 1.0 MB" in out
    assert not settings.job_dir(old).exists() and store.get(old).purged is not None
    assert settings.job_dir(recent).is_dir() and store.get(recent).purged is None
    assert main(args) == 0 and "purged 0 job(s)" in capsys.readouterr().out  # nothing twice

    assert main(["purge", "--older-than", "7", "--data-dir", str(settings.data_dir / "nowhere")]) == 2
    assert "no job service data in" in capsys.readouterr().err


def test_a_purged_case_keeps_its_row_in_its_sweeps_summary(make_settings):
    one_case = {
        "preset": "bridge_washout",
        "parameters": {"dx": 0.5, "t_end": 0.3, "girder": "bearing", "girder_front": 52.0},
        "cases": [{"inflow_velocity": 12.0}],
    }
    with client_for(make_settings(workers=1)) as client:
        sweep = wait_for_sweep(client, client.post("/sweeps", json=one_case).json()["id"])
        row = sweep["summary"]["rows"][0]
        assert row["status"] == "successful" and row["bodies"][0]["peak_force_x"] is not None, row
        answer = client.delete(f"/jobs/{row['job_id']}", params={"purge": "true"})
        assert answer.status_code == 200 and answer.json()["purged"] is not None
        after = client.get(f"/sweeps/{sweep['id']}").json()["summary"]["rows"][0]
        assert after == row
