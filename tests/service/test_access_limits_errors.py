"""Tokens, limits and bad input: each refusal is a documented status with a JSON body
naming the field (and the limit) and the reason."""

from __future__ import annotations

import subprocess
import sys

import pytest
from service_helpers import ALICE, BOB, SHORT_JOB, client_for

from engine import build_preset
from service.auth import digest, load_tokens


def _tokens() -> str:
    return f"alice:{ALICE},bob:sha256:{digest(BOB)}"  # one plain, one given only by its hash


def test_tokens_are_required_and_jobs_are_private(make_settings):
    settings = make_settings(workers=0, tokens=_tokens())
    with client_for(settings) as anonymous:
        refused = anonymous.post("/jobs", json=SHORT_JOB)
        assert refused.status_code == 401 and refused.json()["field"] == "authorization"
        assert refused.headers["www-authenticate"].startswith("Bearer")
        assert (
            anonymous.get("/jobs", headers={"Authorization": "Bearer wrong-token-000000000"}).status_code
            == 401
        )
        assert anonymous.get("/health").json()["tokens_required"] is True
        # open: the health probe, the presets, the schema and the docs; the estimate is not
        for path in ("/health", "/presets", "/presets/bridge_washout", "/openapi.json", "/docs"):
            assert anonymous.get(path).status_code == 200, path
        assert anonymous.post("/estimate", json=SHORT_JOB).status_code == 401
    with client_for(settings, ALICE) as alice, client_for(settings, BOB) as bob:
        assert alice.post("/estimate", json=SHORT_JOB).status_code == 200
        job_id = alice.post("/jobs", json=SHORT_JOB).json()["id"]
        assert alice.get(f"/jobs/{job_id}").status_code == 200
        for method, path in (
            ("GET", f"/jobs/{job_id}"),
            ("DELETE", f"/jobs/{job_id}"),
            ("GET", f"/jobs/{job_id}/results/diagnostics"),
            ("GET", f"/jobs/{job_id}/results/gauges"),
            ("GET", f"/jobs/{job_id}/results/probes"),
            ("GET", f"/jobs/{job_id}/results/report.html"),
            ("GET", f"/jobs/{job_id}/events"),
        ):
            answer = bob.request(method, path)
            assert answer.status_code == 404, (method, path, answer.text)
        assert bob.get("/jobs").json()["total"] == 0
        assert alice.get(f"/jobs/{job_id}").json()["status"] == "accepted"  # Bob's DELETE did nothing


def test_token_table_compares_digests():
    table = load_tokens(f"alice:{ALICE}", None)
    assert table.owner_of(ALICE) == "alice" and table.owner_of(BOB) is None and table.owner_of(None) is None
    assert ALICE not in repr(table)  # kept hashed
    with pytest.raises(ValueError, match="at least 16 characters"):
        load_tokens("alice:short", None)


def test_open_service_refuses_a_public_address(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "engine.cli", "serve", "--host", "0.0.0.0", "--data-dir", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
        env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)},
    )
    assert result.returncode != 0
    assert "only listens on loopback" in result.stderr and "ISPH_TOKENS" in result.stderr


def test_a_short_token_stops_the_service_with_one_line(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "engine.cli", "serve", "--data-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=60,
        env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "ISPH_TOKENS": "alice:secret1"},
    )  # fmt: skip
    assert result.returncode != 0 and "Traceback" not in result.stderr
    assert result.stderr.strip() == "error: ISPH_TOKENS entry 1: a token must be at least 16 characters"


def test_limit_on_particles(make_settings):
    with client_for(make_settings(workers=0, max_particles=1500)) as client:
        answer = client.post("/jobs", json=SHORT_JOB)
        body = answer.json()
        assert answer.status_code == 422 and body["limit"] == "max_particles" and body["limit_value"] == 1500
        assert "use a larger dx" in body["detail"] and body["field"] == "parameters.dx"
        tiny = {"preset": "bridge_washout", "parameters": {"dx": 1e-4}}
        huge = client.post("/jobs", json=tiny)  # refused before a single particle is built
        assert huge.status_code == 422 and huge.json()["limit"] == "max_particles"
        estimate = client.post("/estimate", json=SHORT_JOB).json()
        assert estimate["within_limits"] is False and "1500" in estimate["refusal"]
        # a scene's request names the scene's own field
        scene = build_preset("bridge_washout", **SHORT_JOB["parameters"]).model_dump(mode="json")
        refused = client.post("/jobs", json={"scene": scene}).json()
        assert refused["limit"] == "max_particles" and refused["field"] == "scene.numerics.dx", refused
    # The limit counts the particles the inflow adds: 2005 at the start, 2725 by t = 3 s.
    with client_for(make_settings(workers=0, max_particles=2400)) as client:
        assert client.post("/estimate", json=SHORT_JOB).json()["within_limits"]
        longer = SHORT_JOB | {"parameters": SHORT_JOB["parameters"] | {"t_end": 3.0}}
        estimate = client.post("/estimate", json=longer).json()
        assert estimate["n_particles"] == 2005 and estimate["n_particles_end"] == 2725, estimate
        assert estimate["within_limits"] is False and "its inflow adds 720 by t_end" in estimate["refusal"]
        refused = client.post("/jobs", json=longer)
        assert refused.status_code == 422 and refused.json()["field"] == "parameters.t_end", refused.json()


def test_limit_on_simulated_time(make_settings):
    with client_for(make_settings(workers=0, max_t_end=0.2)) as client:
        answer = client.post("/jobs", json=SHORT_JOB)
        assert answer.status_code == 422
        assert answer.json()["limit"] == "max_t_end" and answer.json()["field"] == "parameters.t_end"


def test_limit_on_queued_jobs_per_token(make_settings):
    settings = make_settings(workers=0, max_queued_per_token=2, tokens=_tokens())
    with client_for(settings, ALICE) as alice, client_for(settings, BOB) as bob:
        assert [alice.post("/jobs", json=SHORT_JOB).status_code for _ in range(2)] == [201, 201]
        third = alice.post("/jobs", json=SHORT_JOB)
        assert third.status_code == 429 and third.json()["limit"] == "max_queued_per_token"
        assert "retry-after" in third.headers
        assert bob.post("/jobs", json=SHORT_JOB).status_code == 201  # the limit is per token
        first = alice.get("/jobs").json()["jobs"][0]["id"]
        alice.delete(f"/jobs/{first}")
        assert alice.post("/jobs", json=SHORT_JOB).status_code == 201  # room again


def test_limit_on_request_size(make_settings):
    with client_for(make_settings(workers=0, max_request_bytes=4096)) as client:
        big = {"preset": "dam_break", "parameters": {"padding": "x" * 5000}}
        answer = client.post("/jobs", json=big)
        assert answer.status_code == 413 and answer.json()["limit"] == "max_request_bytes"

        def chunks():  # no Content-Length: counted as it arrives
            yield b'{"preset": "dam_break", "parameters": {"p": "'
            for _ in range(10):
                yield b"y" * 1000
            yield b'"}}'

        streamed = client.post("/jobs", content=chunks(), headers={"content-type": "application/json"})
        assert streamed.status_code == 413


@pytest.mark.parametrize(
    ("request_body", "status", "field", "words"),
    [
        ({"preset": "no_such_preset"}, 422, "preset", "unknown preset"),
        ({"preset": "dam_break", "parameters": {"colour": 3}}, 422, "parameters.colour", "unknown parameter"),
        ({"preset": "dam_break", "parameters": {"dx": -1}}, 422, "parameters.dx", "must be > 0"),
        ({"preset": "dam_break", "parameters": {"dx": "fine"}}, 422, "parameters.dx", "not a valid float"),
        ({"preset": "dam_break", "scene": {}}, 422, None, "not both"),
        ({}, 422, None, "either"),
        ({"scene": {"dim": 2}}, 422, "scene.domain", "Field required"),
        ({"preset": "dam_break", "extra": 1}, 422, "extra", "Extra inputs"),
    ],
)
def test_bad_job_requests_name_the_field(make_settings, request_body, status, field, words):
    with client_for(make_settings(workers=0)) as client:
        answer = client.post("/jobs", json=request_body)
        body = answer.json()
        assert answer.status_code == status, body
        assert body.get("field") == field and words in body["detail"], body
        assert body["status"] == status and body["title"]
        assert client.get("/jobs").json()["total"] == 0


def test_malformed_json_and_unknown_things(make_settings):
    with client_for(make_settings(workers=0)) as client:
        malformed = client.post("/jobs", content=b'{"preset": ', headers={"content-type": "application/json"})
        assert malformed.status_code == 400 and "not valid JSON" in malformed.json()["detail"]
        assert "at character 11" in malformed.json()["detail"]
        assert "field" not in malformed.json()  # a character offset is no field
        # curl -d without a content type sends a form: say so
        as_form = client.post(
            "/jobs", content=b'{"preset": "dam_break"}', headers={"content-type": "x-www-form-urlencoded"}
        )
        assert as_form.status_code == 422 and "Content-Type: application/json" in as_form.json()["detail"]
        empty = client.post("/jobs", headers={"content-type": "application/json"})
        assert empty.status_code == 422 and "request body is empty" in empty.json()["detail"]
        missing = client.get("/jobs/0123456789abcdef")
        assert missing.status_code == 404 and missing.json()["field"] == "job_id"
        assert client.delete("/jobs/nope").status_code == 404
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        base = f"/jobs/{job_id}/results/bodies/girder"
        not_yet = client.get(base)
        assert not_yet.status_code == 404 and "no results yet" in not_yet.json()["detail"]
        wrong_quantity = client.get(base, params={"quantity": "temperature"})
        assert wrong_quantity.status_code == 422 and wrong_quantity.json()["field"] == "query.quantity"
        backwards = client.get(base, params={"t_start": 2, "t_end": 1})
        assert backwards.status_code == 422 and backwards.json()["field"] == "t_end"
        assert client.get("/presets/nope").status_code == 404
        assert client.get("/no/such/path").json()["status"] == 404


def test_a_method_not_allowed_names_every_method_the_path_serves(make_settings):
    # GET and POST /jobs are two routes: the 405 must name both, not only the first found
    with client_for(make_settings(workers=0)) as client:
        put = client.put("/jobs", json=SHORT_JOB)
        assert put.status_code == 405 and put.headers["allow"] == "GET, HEAD, POST"
        assert put.json()["detail"] == "PUT is not allowed on /jobs; allowed: GET, HEAD, POST"
        post = client.post("/jobs/0123456789abcdef")
        assert post.status_code == 405 and post.headers["allow"] == "DELETE, GET, HEAD"
        assert client.delete("/presets").headers["allow"] == "GET, HEAD"


def test_unknown_body_in_a_finished_job(make_settings):
    from service_helpers import finished, wait_for

    with client_for(make_settings()) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        wait_for(client, job_id, finished)
        answer = client.get(f"/jobs/{job_id}/results/bodies/deck")
        assert answer.status_code == 404 and answer.json()["field"] == "body"
        assert "girder" in answer.json()["detail"]
        assert client.get(f"/jobs/{job_id}/results/bodies").json() == {"bodies": ["girder"]}


def test_gauges_and_probes_of_a_scene_without_them_are_a_404_naming_them(make_settings):
    from service_helpers import finished, wait_for

    with client_for(make_settings()) as client:
        job = {"preset": "taylor_green", "parameters": {"dx": 0.05, "t_end": 0.01}}
        job_id = client.post("/jobs", json=job).json()["id"]
        assert wait_for(client, job_id, finished)["status"] == "successful"
        for kind in ("gauges", "probes"):
            answer = client.get(f"/jobs/{job_id}/results/{kind}")
            assert answer.status_code == 404 and answer.json()["field"] == kind, answer.text
            assert f"this job's scene has no {kind}" in answer.json()["detail"]


def test_presets_and_estimate(make_settings):
    with client_for(make_settings(workers=0)) as client:
        names = [p["name"] for p in client.get("/presets").json()["presets"]]
        assert "bridge_washout" in names and "dam_break" in names
        preset = client.get("/presets/bridge_washout").json()
        params = {p["name"]: p for p in preset["parameters"]}
        assert params["inflow_velocity"]["default"] == 10.0 and params["inflow_velocity"]["units"] == "m/s"
        assert params["girder"]["type"] == "string"
        assert preset["parameters_schema"]["additionalProperties"] is False
        assert set(preset["parameters_schema"]["properties"]) == set(params)
        estimate = client.post("/estimate", json=SHORT_JOB).json()
        assert estimate["within_limits"] and estimate["n_particles"] > 1000 and estimate["steps"] > 10
        assert estimate["wall_seconds"] > 0 and estimate["memory_bytes"] > 1e8
        assert client.get("/health").json()["status"] == "ok"  # queue-only counts as healthy


def test_estimate_refuses_what_it_cannot_count_and_reports_other_limits(make_settings):
    with client_for(make_settings(workers=0, max_t_end=5.0, max_particles=20_000)) as client:
        huge = client.post("/estimate", json={"preset": "taylor_green", "parameters": {"length": 1e6}})
        assert huge.status_code == 422 and huge.json()["limit"] == "max_particles"
        long = client.post("/estimate", json={"preset": "hydrostatic_tank", "parameters": {"t_end": 10.0}})
        assert long.status_code == 200 and long.json()["within_limits"] is False
        assert long.json()["refusal"].startswith("t_end:")
        empty = client.post("/estimate", json={"preset": "hydrostatic_tank", "parameters": {"dx": 10.0}})
        assert empty.status_code == 422 and "holds no particle" in empty.json()["detail"]


def test_absurd_forces_are_refused_not_crashed_on(make_settings):
    with client_for(make_settings(workers=0)) as client:
        for request in (
            {"preset": "poiseuille", "parameters": {"force": 1e200}},
            {"preset": "water_entry", "parameters": {"entry_speed": -1e200}},
            {"preset": "bridge_washout", "parameters": {"inflow_velocity": 1e200}},
        ):
            answer = client.post("/jobs", json=request)
            assert answer.status_code == 422, (request, answer.text)
            assert "Numerical result" not in answer.json()["detail"]
        steps = client.post("/jobs", json={"preset": "poiseuille", "parameters": {"force": 1e12}})
        assert steps.status_code == 422 and steps.json()["limit"] == "max_steps", steps.text


def test_tokens_from_a_file_of_hashed_lines(make_settings, tmp_path):
    from service.auth import new_token

    token, line = new_token("carol")
    assert token not in line and line.startswith("carol:sha256:")
    path = tmp_path / "tokens"
    path.write_text(f"# who may submit jobs\n{line}\n")
    with client_for(make_settings(workers=0, tokens_file=path), token) as carol:
        assert carol.post("/jobs", json=SHORT_JOB).status_code == 201
        assert carol.get("/jobs").json()["jobs"][0]["status"] == "accepted"
    with pytest.raises(ValueError, match="tokens_file"):
        load_tokens(None, tmp_path / "missing")


def test_the_queue_limit_holds_under_concurrent_submissions(make_settings):
    """Many submissions at once cannot together take a token past its limit."""
    from concurrent.futures import ThreadPoolExecutor

    with client_for(make_settings(workers=0, max_queued_per_token=3)) as client:
        with ThreadPoolExecutor(max_workers=8) as pool:
            codes = list(pool.map(lambda _: client.post("/jobs", json=SHORT_JOB).status_code, range(12)))
        assert sorted(codes) == [201] * 3 + [429] * 9
        assert client.get("/jobs").json()["total"] == 3


def test_each_job_gets_its_share_of_the_cores_and_health_says_how_many(make_settings, monkeypatch):
    import engine.workers
    from service.settings import Settings

    monkeypatch.setattr(engine.workers, "available_cores", lambda: 2)
    assert make_settings(workers=1).threads_per_job() == 2
    assert make_settings(workers=2).threads_per_job() == 1  # all busy: not four threads on two cores
    assert make_settings(workers=2).threads_per_job(jobs_at_once=1) == 2  # a job alone
    assert make_settings(workers=2, job_threads=2).threads_per_job() == 2
    assert make_settings(workers=2, job_threads=1).threads_per_job(jobs_at_once=1) == 1
    with pytest.raises(ValueError, match="job_threads"):
        Settings(job_threads=0)
    with client_for(make_settings(workers=2)) as client:
        assert client.get("/health").json()["threads_per_job"] == 2  # idle: a job would start alone
    with client_for(make_settings(workers=2, job_threads=1)) as client:
        assert client.get("/health").json()["threads_per_job"] == 1


def test_a_job_checkpoints_every_checkpoint_seconds_of_its_estimated_work(tmp_path):
    """The default checkpoint interval follows the estimate: t_end * checkpoint_seconds /
    estimated wall seconds; a scene's own interval is kept."""
    import dataclasses

    from engine import build_preset
    from engine.estimate import estimate
    from service.settings import Settings
    from service.submit import with_checkpoints

    scene = build_preset("bridge_washout", dx=0.5, girder="bearing", t_end=3.0)
    cost = estimate(scene)
    # A job estimated at half the setting: an interval of twice its t_end, so it checkpoints
    # only where it is stopped; one estimated at ten times the setting: every tenth of t_end.
    short = Settings(data_dir=tmp_path, checkpoint_seconds=2.0 * cost.wall_seconds)
    assert with_checkpoints(scene, cost, short).output.checkpoint_interval == pytest.approx(6.0)
    settings = Settings(data_dir=tmp_path, checkpoint_seconds=60.0)
    long = dataclasses.replace(cost, wall_seconds=600.0)
    assert with_checkpoints(scene, long, settings).output.checkpoint_interval == pytest.approx(0.3)
    hour = dataclasses.replace(cost, wall_seconds=3600.0)
    assert with_checkpoints(scene, hour, settings).output.checkpoint_interval == pytest.approx(3.0 / 60)
    own = build_preset("bridge_washout", dx=0.5, girder="bearing", t_end=3.0, checkpoint_interval=0.5)
    assert with_checkpoints(own, hour, settings).output.checkpoint_interval == 0.5


def test_an_isph_variable_that_is_no_setting_is_named_at_start(make_settings, monkeypatch, caplog):
    """pydantic-settings skips unknown variables: a typo or a renamed setting (the old
    ISPH_CHECKPOINT_FRACTION) is named in the log instead of being ignored silently."""
    import logging

    from service.settings import ignored_variables

    environ = {
        "ISPH_CHECKPOINT_FRACTION": "0.05",
        "ISPH_WORKERS": "2",
        "ISPH_FUZZ_EXAMPLES": "9",
        "HOME": "/",
    }
    assert ignored_variables(environ) == ["ISPH_CHECKPOINT_FRACTION"]
    monkeypatch.setenv("ISPH_CHEKPOINT_SECONDS", "30")
    with caplog.at_level(logging.WARNING, logger="isph.service"), client_for(make_settings(workers=0)):
        pass
    assert any("ISPH_CHEKPOINT_SECONDS is not a setting" in r.getMessage() for r in caplog.records)


def test_a_store_caught_while_its_job_makes_it_is_no_results_yet_not_a_500(make_settings):
    """A job's store has its groups a moment before their arrays (when the job starts, or
    starts again from t = 0 after its worker died): read then, it is a 404 saying so."""
    import zarr

    settings = make_settings(workers=0)
    with client_for(settings) as client:
        job_id = client.post("/jobs", json=SHORT_JOB).json()["id"]
        store = settings.job_dir(job_id) / "results.zarr"
        root = zarr.open_group(store=str(store), mode="w")
        root.create_array("time", shape=(0,), dtype="f8")
        root.create_group("bodies/girder")  # and no arrays in it yet, nor diagnostics
        for path in (
            f"/jobs/{job_id}/results/bodies/girder?quantity=force",
            f"/jobs/{job_id}/results/diagnostics",
        ):
            answer = client.get(path)
            assert answer.status_code == 404, (path, answer.text)
            assert "being written" in answer.json()["detail"]


def test_a_common_parameter_is_refused_at_the_parameter_the_client_gave(make_settings):
    """dt, cfl, t_end and the output intervals set scene fields (numerics.dt, output.*):
    a refusal names the parameter sent, parameters.dt, not the scene's field."""
    with client_for(make_settings(workers=0)) as client:
        for name, value in (("dt", -1.0), ("cfl", 5.0), ("t_end", -1.0), ("history_interval", -1.0)):
            answer = client.post("/jobs", json={"preset": "bridge_washout", "parameters": {name: value}})
            body = answer.json()
            assert answer.status_code == 422 and body["field"] == f"parameters.{name}", body
            assert body["detail"].startswith(f"parameters.{name}: ") and repr(value) in body["detail"], body
        listed = client.post(
            "/estimate", json={"preset": "bridge_washout", "parameters": {"dx": [0.5]}}
        ).json()
        assert listed["field"] == "parameters.dx", listed
        assert listed["detail"] == "parameters.dx: must be a number, true/false or text, not a list", listed
        # null is the documented default of t_end: the preset's own end time
        default = client.post("/estimate", json={"preset": "bridge_washout", "parameters": {"t_end": None}})
        assert default.status_code == 200 and default.json()["t_end"] == 3.0, default.text


def test_too_many_steps_from_a_fixed_dt_names_dt(make_settings):
    with client_for(make_settings(workers=0)) as client:
        answer = client.post(
            "/jobs", json={"preset": "bridge_washout", "parameters": {"dx": 0.5, "dt": 1e-9}}
        )
        body = answer.json()
        assert answer.status_code == 422 and body["limit"] == "max_steps", body
        assert body["field"] == "parameters.dt" and "use a larger dt" in body["detail"], body


def test_head_answers_as_get_without_the_body(make_settings):
    with client_for(make_settings(workers=0)) as client:
        for path in ("/health", "/presets/bridge_washout", "/jobs/nope"):
            head, get = client.head(path), client.get(path)
            assert head.status_code == get.status_code and head.content == b"", path
            assert head.headers["content-length"] == get.headers["content-length"] == str(len(get.content))
        refused = client.request("PATCH", "/jobs")
        assert refused.status_code == 405 and "HEAD" in refused.headers["allow"]
