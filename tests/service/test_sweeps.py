"""Parameter sweeps: one job per case of a grid or a list, every case checked before any job
is made, and a summary table read from the cases' results stores; `isph sweep` on this machine."""

from __future__ import annotations

import csv
import io
import json
import math
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest
import zarr
from service_helpers import ALICE, BOB, client_for, wait_for, wait_for_sweep

from engine.forces import held_force_mean, running_mean_peak
from engine.scene import SceneError
from engine.workers import share_of_cores
from service import sweeps
from service.auth import digest
from service.store import JobStore
from service.worker import pid_alive

# The girder 2 m past the end of the reservoir, so that the bore strikes it within 0.1 s: a
# bearing friction of 0.3 gives way before t = 0.3 s, one of 3.0 holds. About 30 steps a case.
COMMON = {"dx": 0.5, "t_end": 0.3, "girder": "bearing", "girder_front": 52.0}
GRID = {"inflow_velocity": [8.0, 12.0], "friction": [0.3, 3.0]}
SWEEP = {"preset": "bridge_washout", "parameters": COMMON, "grid": GRID}
LISTED = {
    "preset": "bridge_washout",
    "parameters": COMMON,
    "cases": [{"inflow_velocity": 8.0}, {"inflow_velocity": 12.0, "friction": 0.3}],
}


def _tokens() -> str:
    return f"alice:{ALICE},bob:sha256:{digest(BOB)}"


def _history(client, job_id: str, quantity: str) -> tuple[np.ndarray, np.ndarray]:
    answer = client.get(f"/jobs/{job_id}/results/bodies/girder", params={"quantity": quantity}).json()
    return np.array(answer["time"]), np.array(answer["values"], dtype=float)


def test_a_grid_runs_every_case_and_its_summary_matches_each_jobs_histories(make_settings):
    settings = make_settings(workers=2)
    with client_for(settings) as client:
        answer = client.post("/sweeps", json=SWEEP)
        assert answer.status_code == 201, answer.text
        sweep = answer.json()
        assert answer.headers["location"] == f"/sweeps/{sweep['id']}"
        assert sweep["n_cases"] == 4 and sweep["grid"] == GRID and sweep["estimated_wall_seconds"] > 0
        assert [c["parameters"] for c in sweep["cases"]] == [
            {"inflow_velocity": 8.0, "friction": 0.3},
            {"inflow_velocity": 8.0, "friction": 3.0},
            {"inflow_velocity": 12.0, "friction": 0.3},
            {"inflow_velocity": 12.0, "friction": 3.0},
        ]
        assert sweep["cases"][2]["name"] == "case02-inflow_velocity=12-friction=0.3"
        # each case is an ordinary job: the merged parameters, its estimate and checkpoints
        store = JobStore(settings.database)
        for case in sweep["cases"]:
            job = client.get(f"/jobs/{case['job_id']}").json()
            assert job["parameters"] == COMMON | case["parameters"] and job["sweep_id"] == sweep["id"]
            assert job["estimate"]["n_particles"] > 1000
            assert {"rel": "up", "href": f"/sweeps/{sweep['id']}"}.items() <= job["links"][-1].items()
            scene = store.get(case["job_id"]).scene
            every = settings.checkpoint_seconds / job["estimate"]["wall_seconds"]
            assert scene["output"]["checkpoint_interval"] == pytest.approx(0.3 * every)

        done = wait_for_sweep(client, sweep["id"])
        assert done["status"] == "successful", [c["message"] for c in done["cases"]]
        assert done["progress"] == 100 and done["counts"]["successful"] == 4
        summary = done["summary"]
        assert len(summary["rows"]) == 4 and summary["units"]["peak_force_x"] == "N/m in 2D, N in 3D"
        for row, case in zip(summary["rows"], done["cases"]):
            assert row["job_id"] == case["job_id"] and row["sim_time"] == pytest.approx(0.3)
            (girder,) = row["bodies"]
            time_, force = _history(client, case["job_id"], "force")
            _, released = _history(client, case["job_id"], "released")
            _, displacement = _history(client, case["job_id"], "displacement")
            gave_way = np.flatnonzero(released == 1.0)
            release = time_[gave_way[0]] if gave_way.size else None
            # the force figures are those of the rows where the girder stood: to the release
            stood = gave_way[0] + 1 if gave_way.size else time_.size
            assert math.isfinite(girder["peak_force_x"]) and girder["peak_force_x"] > 0
            assert girder["peak_force_x"] == force[:stood, 0].max()
            # the running mean over 0.1 s of the history the job serves, below the one-step peak
            assert girder["smoothed_peak_force_x"] == pytest.approx(
                running_mean_peak(time_[:stood], force[:stood, 0], 0.1)
            )
            assert 0 < girder["smoothed_peak_force_x"] <= girder["peak_force_x"]
            assert girder["release_time"] == release
            # the bearings gave way where their settled force (its 0.1 s mean) passed their
            # capacity, and held below it
            settled = held_force_mean(time_[:stood], force[:stood], 0.1)
            if gave_way.size:
                assert girder["release_force_x"] == pytest.approx(settled[-1, 0])
                assert girder["bearing_utilisation"] < 1.0
                assert girder["peak_force_x_after_release"] == force[stood:, 0].max()
            else:
                assert girder["release_force_x"] is None and girder["bearing_utilisation"] <= 1.0
                assert girder["peak_force_x_after_release"] is None
            assert girder["final_speed"] >= 0.0
            # the mean from the impact stops where the bearings gave way, else at the last row
            assert girder["impact_end"] == (release if gave_way.size else time_[-1])
            within = (time_ >= girder["impact_time"]) & (time_ <= girder["impact_end"])
            assert girder["impact_mean_force_x"] == pytest.approx(
                np.trapezoid(force[within, 0], time_[within]) / (girder["impact_end"] - girder["impact_time"])
            )
            assert girder["peak_uplift"] == force[:stood, 2].max()
            assert girder["final_displacement"] == {"x": displacement[-1, 0], "z": displacement[-1, 2]}
            _, rotation = _history(client, case["job_id"], "rotation")
            assert girder["final_rotation"] == {"y": rotation[-1, 1]}
        rows = summary["rows"]
        # friction 0.3 lets the bearings give way, 3.0 holds them; a faster bore pushes harder
        assert [r["bodies"][0]["release_time"] is not None for r in rows] == [True, False, True, False]
        assert rows[2]["bodies"][0]["peak_force_x"] > rows[0]["bodies"][0]["peak_force_x"]
        assert rows[1]["bodies"][0]["final_displacement"] == {"x": 0.0, "z": 0.0}

        table = client.get(f"/sweeps/{sweep['id']}", params={"format": "csv"})
        assert table.status_code == 200 and table.headers["content-type"].startswith("text/csv")
        lines = table.text.strip().splitlines()
        assert lines[0].split(",") == summary["columns"] and len(lines) == 5
        assert summary["columns"][:6] == ["case", "name", "inflow_velocity", "friction", "status", "sim_time"]
        for parsed, row in zip(csv.DictReader(io.StringIO(table.text)), rows):
            girder = row["bodies"][0]
            assert float(parsed["girder_peak_force_x"]) == girder["peak_force_x"]
            assert float(parsed["girder_final_displacement_z"]) == girder["final_displacement"]["z"]
            assert parsed["girder_release_time"] == (
                "" if girder["release_time"] is None else repr(girder["release_time"])
            )
            assert parsed["status"] == "successful" and parsed["name"] == row["name"]


def test_an_explicit_list_of_cases_and_the_list_of_sweeps(make_settings):
    with client_for(make_settings(workers=0)) as client:
        sweep = client.post("/sweeps", json=LISTED).json()
        assert sweep["grid"] is None and sweep["status"] == "accepted" and sweep["counts"]["accepted"] == 2
        assert [c["name"] for c in sweep["cases"]] == [
            "case00-inflow_velocity=8",
            "case01-inflow_velocity=12-friction=0.3",
        ]
        second = client.get(f"/jobs/{sweep['cases'][1]['job_id']}").json()
        assert second["parameters"] == COMMON | {"inflow_velocity": 12.0, "friction": 0.3}
        # no results yet: a row per case, with nulls
        rows = sweep["summary"]["rows"]
        assert [r["status"] for r in rows] == ["accepted", "accepted"]
        assert rows[0]["bodies"] == [
            {
                "body": "girder",
                "motion": "bearing",
                "peak_force_x": None,
                "smoothed_peak_force_x": None,
                "impact_time": None,
                "impact_end": None,
                "impact_mean_force_x": None,
                "peak_uplift": None,
                "release_time": None,
                "release_force_x": None,
                "release_cause": None,
                "bearing_utilisation": None,
                "bearing_utilisation_time": None,
                "bearing_lift_utilisation": None,
                "peak_force_x_after_release": None,
                "unseated_time": None,
                "final_speed": None,
                "final_displacement": {"x": None, "z": None},
                "final_rotation": {"y": None},
                "shape_weight": None,
            }
        ]
        text = client.get(f"/sweeps/{sweep['id']}", params={"format": "csv"}).text
        header, first, _ = text.strip().splitlines()
        assert header.startswith("case,name,inflow_velocity,friction,status,sim_time,girder_peak_force_x")
        assert first == "0,case00-inflow_velocity=8,8.0,,accepted,0.0,,,,,,,,,,,,,,,,,,"

        ids = [sweep["id"]] + [client.post("/sweeps", json=LISTED).json()["id"] for _ in range(2)]
        page = client.get("/sweeps", params={"limit": 2}).json()
        assert page["total"] == 3 and [s["id"] for s in page["sweeps"]] == ids[:0:-1]
        assert [link["rel"] for link in page["links"]] == ["self", "next"]
        assert page["sweeps"][0]["summary"] is None and len(page["sweeps"][0]["cases"]) == 2
        rest = client.get("/sweeps", params={"limit": 2, "offset": 2}).json()
        assert [s["id"] for s in rest["sweeps"]] == ids[:1] and "prev" in [x["rel"] for x in rest["links"]]
        assert client.get("/jobs").json()["total"] == 6


@pytest.mark.parametrize(
    ("request_body", "field", "start", "limit"),
    [
        (
            {"preset": "bridge_washout", "cases": [{"dx": 0.5}, {"dx": 0.5}, {"dx": 0.5}, {"dx": -1}]},
            "cases[3].dx",
            "case 3 (dx=-1): dx: particle spacing must be > 0 m",
            None,
        ),
        (
            {"preset": "bridge_washout", "grid": {"inflow_velocity": [8.0], "girder": ["fixed", "hinged"]}},
            "grid.girder",
            "case 1 (inflow_velocity=8, girder=hinged): girder: 'hinged' is not one of",
            None,
        ),
        (
            {"preset": "bridge_washout", "grid": {"dx": [0.5], "colour": [1, 2]}},
            "grid.colour",
            "case 0 (dx=0.5, colour=1): colour: unknown parameter",
            None,
        ),
        (
            {
                "preset": "bridge_washout",
                "parameters": {"dx": 0.5},
                "cases": [{"t_end": 0.3}, {"t_end": 100.0}],
            },
            "cases[1].t_end",
            "case 1 (t_end=100): t_end: 100 s is above this service's limit of 60 s",
            "max_t_end",
        ),
        (
            {"preset": "bridge_washout", "parameters": {"dx": 0.5}, "grid": {"length": [95.0, 5000.0]}},
            "parameters.dx",  # what the particle limit asks to change
            "case 1 (length=5000): particles: the scene has",
            "max_particles",
        ),
        (
            {"preset": "bridge_washout", "parameters": {"dx": -1}, "grid": {"friction": [0.3]}},
            "parameters.dx",
            "case 0 (friction=0.3): dx: particle spacing must be > 0 m",
            None,
        ),
        (
            {"preset": "bridge_washout", "parameters": {"dx": 0.5}, "grid": {"friction": [0.3, -1.0]}},
            "grid.friction",  # refused at the scene field the preset sets from it
            "case 1 (friction=-1):",
            None,
        ),
        ({"preset": "no_such_preset", "grid": {"dx": [0.5]}}, "preset", "preset: unknown preset", None),
        ({"preset": "bridge_washout", "grid": {"dx": []}}, "grid.dx", "grid.dx: List should have", None),
        ({"preset": "bridge_washout", "cases": []}, "cases", "cases: List should have", None),
        ({"preset": "bridge_washout"}, None, "give either `grid` or `cases`", None),
    ],
)
def test_an_invalid_case_refuses_the_whole_sweep(make_settings, request_body, field, start, limit):
    with client_for(make_settings(workers=0, max_particles=20_000)) as client:
        answer = client.post("/sweeps", json=request_body)
        body = answer.json()
        assert answer.status_code == 422, body
        assert body.get("field") == field and body["detail"].startswith(start), body
        assert body.get("limit") == limit
        assert client.get("/jobs").json()["total"] == 0 and client.get("/sweeps").json()["total"] == 0


def test_limit_on_cases_per_sweep(make_settings):
    with client_for(make_settings(workers=0, max_sweep_cases=3)) as client:
        answer = client.post("/sweeps", json=SWEEP)
        body = answer.json()
        assert answer.status_code == 422 and body["limit"] == "max_sweep_cases" and body["limit_value"] == 3
        assert body["field"] == "grid" and "4 cases" in body["detail"]
        listed = client.post("/sweeps", json=LISTED | {"cases": [{}] * 4})
        assert listed.status_code == 422 and listed.json()["field"] == "cases"
        huge = {"preset": "bridge_washout", "grid": {f"p{i}": list(range(10)) for i in range(15)}}
        refused = client.post("/sweeps", json=huge)  # counted, never expanded
        assert refused.status_code == 422 and refused.json()["limit"] == "max_sweep_cases"
        assert client.get("/jobs").json()["total"] == 0
        assert client.post("/sweeps", json=LISTED | {"cases": [{}] * 3}).status_code == 201


def test_limit_on_queued_jobs_applies_to_the_whole_sweep(make_settings):
    settings = make_settings(workers=0, max_queued_per_token=5, tokens=_tokens())
    job = {"preset": "bridge_washout", "parameters": COMMON}
    with client_for(settings, ALICE) as alice, client_for(settings, BOB) as bob:
        first = [alice.post("/jobs", json=job).json()["id"] for _ in range(2)][0]
        answer = alice.post("/sweeps", json=SWEEP)  # 2 + 4 > 5
        body = answer.json()
        assert (
            answer.status_code == 429 and body["limit"] == "max_queued_per_token" and body["limit_value"] == 5
        )
        assert "retry-after" in answer.headers and "4 cases" in body["detail"]
        assert alice.get("/jobs").json()["total"] == 2 and alice.get("/sweeps").json()["total"] == 0
        assert bob.post("/sweeps", json=SWEEP).status_code == 201  # the limit is per token
        assert alice.post("/sweeps", json=LISTED).status_code == 201  # 2 + 2 <= 5
        alice.delete(f"/jobs/{first}")
        assert alice.post("/sweeps", json=LISTED).status_code == 201  # room again: 3 + 2 <= 5
        assert alice.post("/sweeps", json=LISTED | {"cases": [{}]}).status_code == 429


def test_sweeps_are_private(make_settings):
    settings = make_settings(workers=0, tokens=_tokens())
    with client_for(settings, ALICE) as alice, client_for(settings, BOB) as bob:
        sweep = alice.post("/sweeps", json=LISTED).json()
        for method, path, params in (
            ("GET", f"/sweeps/{sweep['id']}", None),
            ("GET", f"/sweeps/{sweep['id']}", {"format": "csv"}),
            ("DELETE", f"/sweeps/{sweep['id']}", None),
            ("GET", f"/jobs/{sweep['cases'][0]['job_id']}", None),
        ):
            answer = bob.request(method, path, params=params)
            assert answer.status_code == 404, (method, path, answer.text)
        assert bob.get(f"/sweeps/{sweep['id']}").json()["field"] == "sweep_id"
        assert bob.get("/sweeps").json()["total"] == 0
        assert alice.get(f"/sweeps/{sweep['id']}").json()["status"] == "accepted"  # Bob's DELETE did nothing
        with client_for(settings) as anonymous:
            assert anonymous.post("/sweeps", json=LISTED).status_code == 401


def test_dismissing_a_sweep_dismisses_every_case(make_settings):
    settings = make_settings(workers=1)
    long_first = LISTED | {"cases": [{"t_end": 4.5}, {}, {"friction": 3.0}]}
    with client_for(settings) as client:
        sweep = client.post("/sweeps", json=long_first).json()
        first = sweep["cases"][0]["job_id"]
        wait_for(client, first, lambda j: j["status"] == "running" and j["step"] > 2, what="running")
        pid = JobStore(settings.database).get(first).pid
        answer = client.delete(f"/sweeps/{sweep['id']}")
        assert answer.status_code == 200
        dismissed = answer.json()
        assert dismissed["status"] == "dismissed" and dismissed["counts"]["dismissed"] == 3
        messages = [c["message"] for c in dismissed["cases"]]
        assert messages[0].startswith("dismissed by its owner with its sweep while running at t =")
        assert messages[1:] == ["dismissed by its owner with its sweep while accepted"] * 2
        wait_for(client, first, lambda _job: not pid_alive(pid), timeout=15, what="its process gone")
        time.sleep(0.5)
        for case in client.delete(f"/sweeps/{sweep['id']}").json()["cases"]:  # again: no change
            job = client.get(f"/jobs/{case['job_id']}").json()
            assert job["status"] == "dismissed"
        assert client.get(f"/jobs/{sweep['cases'][1]['job_id']}").json()["started"] is None
        assert client.get(f"/jobs/{sweep['cases'][2]['job_id']}").json()["started"] is None


def test_idempotent_resubmission(make_settings):
    with client_for(make_settings(workers=0)) as client:
        key = {"Idempotency-Key": "washout-sweep-3"}
        first = client.post("/sweeps", json=SWEEP, headers=key)
        again = client.post("/sweeps", json=SWEEP, headers=key)
        assert first.status_code == 201 and again.status_code == 200
        assert again.json()["id"] == first.json()["id"]
        assert again.headers["location"] == first.headers["location"]
        assert again.json()["cases"] == first.json()["cases"]
        assert client.get("/sweeps").json()["total"] == 1 and client.get("/jobs").json()["total"] == 4
        other = SWEEP | {"grid": GRID | {"friction": [0.3]}}
        conflict = client.post("/sweeps", json=other, headers=key)
        assert conflict.status_code == 409 and conflict.json()["field"] == "idempotency-key"
        assert client.post("/sweeps", json=SWEEP).json()["id"] != first.json()["id"]
        assert client.get("/jobs").json()["total"] == 8


def test_an_older_store_gains_sweeps(tmp_path):
    path = tmp_path / "jobs.sqlite3"
    with sqlite3.connect(path) as db:  # the first release's jobs table: no resumes, no sweeps
        db.execute(
            "CREATE TABLE jobs (id TEXT PRIMARY KEY, owner TEXT NOT NULL, status TEXT NOT NULL, preset TEXT, "
            "parameters TEXT, scene TEXT NOT NULL, request_digest TEXT NOT NULL, idempotency_key TEXT, "
            "estimate TEXT, t_end REAL NOT NULL, created REAL NOT NULL, updated REAL NOT NULL, started REAL, "
            "finished REAL, heartbeat REAL, progress REAL NOT NULL DEFAULT 0, "
            "sim_time REAL NOT NULL DEFAULT 0, step INTEGER NOT NULL DEFAULT 0, "
            "message TEXT NOT NULL DEFAULT '', pid INTEGER, summary TEXT)"
        )
        db.execute(
            "INSERT INTO jobs (id, owner, status, scene, request_digest, t_end, created, updated) "
            "VALUES ('old', 'alice', 'successful', '{}', 'd', 1.0, 1.0, 1.0)"
        )
    store = JobStore(path)
    job = store.get("old")
    assert job.sweep_id is None and job.resumes == 0 and job.status == "successful"
    assert store.list_sweeps("alice") == ([], 0)


def test_isph_sweep_runs_every_case_and_writes_the_summary(tmp_path):
    out = tmp_path / "sweep"
    command = [sys.executable, "-m", "engine.cli", "sweep", "bridge_washout", "--out", str(out)]
    common = ["--set", "dx=0.5", "--set", "t_end=0.2", "--set", "girder_front=52"]
    refused = subprocess.run(
        command + ["--grid", "dx=0.5,-1", "--grid", "inflow_velocity=8"] + common[2:],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert refused.returncode == 2, refused.stderr
    assert "case 1 (dx=-1, inflow_velocity=8): parameters.dx: " in refused.stderr and not out.exists()

    result = subprocess.run(
        command + ["--grid", "inflow_velocity=8,12", "--workers", "2"] + common,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert result.returncode == 0, result.stderr
    assert "[2/2]" in result.stderr and "girder_peak_force_x" in result.stdout
    threads = share_of_cores(2)  # two cases at once share the cores
    assert f"2 cases, 2 at once, {threads} thread(s) each" in result.stderr
    rows = list(csv.DictReader(io.StringIO((out / "summary.csv").read_text())))
    assert [r["name"] for r in rows] == ["case00-inflow_velocity=8", "case01-inflow_velocity=12"]
    assert list(rows[0]) == [
        "case",
        "name",
        "inflow_velocity",
        "status",
        "sim_time",
        "girder_peak_force_x",
        "girder_smoothed_peak_force_x",
        "girder_impact_time",
        "girder_impact_end",
        "girder_impact_mean_force_x",
        "girder_peak_uplift",
        "girder_release_time",
        "girder_release_force_x",
        "girder_release_cause",
        "girder_bearing_utilisation",
        "girder_bearing_utilisation_time",
        "girder_bearing_lift_utilisation",
        "girder_peak_force_x_after_release",
        "girder_unseated_time",
        "girder_final_speed",
        "girder_final_displacement_x",
        "girder_final_displacement_z",
        "girder_final_rotation_y",
    ]
    for row in rows:
        store = zarr.open_group(str(out / row["name"] / "results.zarr"), mode="r")
        assert row["status"] == "successful" and float(row["sim_time"]) == pytest.approx(0.2)
        assert store.attrs["threads"] == threads
        gave_way = np.flatnonzero(np.asarray(store["bodies/girder/released"][:]) == 1.0)
        stood = gave_way[0] + 1 if gave_way.size else None  # the rows up to a release
        force = np.asarray(store["bodies/girder/force"][:stood])
        assert float(row["girder_peak_force_x"]) == force[:, 0].max() > 0
        time_ = np.asarray(store["time"][:stood])
        assert float(row["girder_smoothed_peak_force_x"]) == pytest.approx(
            running_mean_peak(time_, force[:, 0])
        )
        assert float(row["girder_peak_uplift"]) == force[:, 2].max()
        assert float(row["girder_final_displacement_x"]) == store["bodies/girder/displacement"][-1, 0]
    assert float(rows[1]["girder_peak_force_x"]) > float(rows[0]["girder_peak_force_x"])
    plan = json.loads((out / "sweep.json").read_text())  # the values typed, not the command line's text
    assert plan["grid"] == {"inflow_velocity": [8.0, 12.0]}
    assert [case["parameters"] for case in plan["cases"]] == [
        {"inflow_velocity": 8.0},
        {"inflow_velocity": 12.0},
    ]
    assert all(not isinstance(value, str) or key == "girder" for key, value in plan["parameters"].items())

    # The same --out again is refused, touching nothing; --overwrite replaces the sweep.
    again = subprocess.run(
        command + ["--grid", "inflow_velocity=10"] + common, capture_output=True, text=True, timeout=120
    )
    assert again.returncode == 2 and "already holds a sweep" in again.stderr and "--overwrite" in again.stderr
    assert (out / "case01-inflow_velocity=12" / "results.zarr").exists()
    replaced = subprocess.run(
        command + ["--grid", "inflow_velocity=10", "--overwrite"] + common,
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert replaced.returncode == 0, replaced.stderr
    assert sorted(p.name for p in out.iterdir()) == ["case00-inflow_velocity=10", "summary.csv", "sweep.json"]


def test_clear_sweep_removes_its_cases_runs_and_keeps_other_files(tmp_path):
    from service.sweeps import clear_sweep

    names = ["case00-friction=0.3", "case01-friction=0.6"]
    (tmp_path / "sweep.json").write_text(json.dumps({"cases": [{"name": n} for n in names]}))
    (tmp_path / "summary.csv").write_text("case\n")
    for name in names:
        (tmp_path / name / "results.zarr").mkdir(parents=True)
    (tmp_path / names[1] / "notes.txt").write_text("mine")
    (tmp_path / "README.txt").write_text("mine")
    assert clear_sweep(tmp_path) == names + ["sweep.json", "summary.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.txt", names[1]]
    assert [p.name for p in (tmp_path / names[1]).iterdir()] == ["notes.txt"]


def test_a_sweep_over_dim_leaves_a_3d_span_out_of_its_2d_cases(make_settings):
    """A common parameter that shapes only one dimension's scenes goes to those cases; the
    others leave it out and say so (a single 2D run given a span is refused)."""
    body = {
        "preset": "bridge_washout",
        "parameters": {"dx": 1.0, "t_end": 0.1, "span": 4.0, "girder": "fixed"},
        "grid": {"dim": [2, 3]},
    }
    with client_for(make_settings(workers=0)) as client:
        answer = client.post("/sweeps", json=body)
        assert answer.status_code == 201, answer.json()
        cases = answer.json()["cases"]
        assert [c["left_out"] for c in cases] == [["span"], []]
        scenes = [client.get(f"/jobs/{c['job_id']}").json() for c in cases]
        assert [s["parameters"].get("span") for s in scenes] == [None, 4.0]
        single = client.post(
            "/jobs", json={"preset": "bridge_washout", "parameters": {"dx": 1.0, "span": 4.0}}
        )
        assert single.status_code == 422 and single.json()["field"] == "parameters.span", single.json()

    built = sweeps.build_cases("dam_break", {"dim": [2, 3]}, {"dx": 0.146 / 4, "span": 0.05})
    assert [scene.dim for _, scene in built] == [2, 3]
    assert built[1][1].domain.hi[1] - built[1][1].domain.lo[1] > 0.05
    assert (
        sweeps.left_out_note(["span"])
        == "span left out: shapes nothing in this case's scene (given for the sweep's other cases)"
    )


def test_a_sweep_over_girder_leaves_the_bearings_out_of_its_fixed_case(make_settings):
    """friction shapes only a girder on bearings: a fixed case leaves the common one out,
    a single fixed run given one is refused, and a sweep none of whose cases it shapes too."""
    body = {
        "preset": "bridge_washout",
        "parameters": {"dx": 1.0, "t_end": 0.1, "friction": 0.3},
        "grid": {"girder": ["fixed", "bearing"]},
    }
    with client_for(make_settings(workers=0)) as client:
        answer = client.post("/sweeps", json=body)
        assert answer.status_code == 201, answer.json()
        assert [c["left_out"] for c in answer.json()["cases"]] == [["friction"], []]
        single = client.post(
            "/jobs", json={"preset": "bridge_washout", "parameters": {"girder": "free", "friction": 0.3}}
        )
        problem = single.json()
        assert single.status_code == 422 and problem["field"] == "parameters.friction", problem
        assert "with girder = bearing, and this one has girder = free" in problem["detail"], problem
        none = client.post("/sweeps", json=body | {"grid": {"girder": ["fixed", "free"]}})
        problem = none.json()
        assert none.status_code == 422 and problem["field"] == "parameters.friction", problem
        assert "shapes nothing in any case of this sweep" in problem["detail"], problem
        info = client.get("/presets/bridge_washout").json()
        friction = next(p for p in info["parameters"] if p["name"] == "friction")
        assert friction["needs"] == {"parameter": "girder", "values": ["bearing"]}
        assert info["parameters_schema"]["properties"]["friction"]["description"].endswith(
            "(only with girder = bearing)"
        )

    with pytest.raises(SceneError, match="parameters.span: shapes nothing in any case of this sweep"):
        sweeps.build_cases("dam_break", {"dim": [2]}, {"dx": 0.146 / 4, "span": 0.05})
