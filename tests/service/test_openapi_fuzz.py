"""Fuzzing the job service over its own OpenAPI schema with schemathesis (4.x).

Schemathesis reads `/openapi.json` from the ASGI app and generates requests for every operation:
the schema's examples, its coverage cases (boundaries, missing and wrong-typed values, other HTTP
methods) and random valid and invalid (negative) data. Every response must pass four checks:

- not_a_server_error: no 5xx (an unhandled exception in the app reaches the test as that
  exception, as Starlette re-raises it after sending the 500, with a curl line to reproduce);
- status_code_conformance: the status code is one the operation documents;
- content_type_conformance: the Content-Type is one documented for that status;
- response_schema_conformance: the body matches the documented schema (for the
  `text/event-stream` of GET /jobs/{job_id}/events, schemathesis reads the documented schema
  as the schema of each event, as Open API before 3.2 has it).

Stricter checks (positive data accepted, ...) are not asserted (the Allow header of a 405 is
tested in test_access_limits_errors.py): a
schema-valid JobRequest can still name an unknown preset, and that 422 is by design.

Random job ids only ever give 404s, so three groups of tests run:

- test_fuzz_any*: every operation, with the generated path parameters;
- test_fuzz_seeded_job*: the /jobs/{job_id}... operations with job_id set to one seeded job,
  which has finished and has a real results store (a 2D bridge washout at dx = 0.5 m run for
  a few steps to t = 0.03 s, in this process, about half a second), so results come back as
  JSON, CSV and zip and the query parameters (quantity, format, t_start, t_end) are fuzzed on
  real data; test_fuzz_seeded_history* also sets the body name to the girder;
- test_preset_requests*: POST /estimate and POST /jobs with a real preset and real parameter
  names carrying fuzzed values (the schema cannot tell the fuzzer the preset or parameter
  names, so without this nearly every generated request stops at "unknown preset"), plus the
  requests in FOUND (5xx the fuzzer found, kept as explicit examples so that every run tries
  them); and GET /presets/{name} for every preset.

The service is built with `workers=0` (queue only): submitted jobs stay `accepted` and nothing
runs in the background. The limits are small so that the fuzzer reaches them and nothing a
request asks for is expensive: `max_t_end=5` s is below many generated t_end values;
`max_particles=20000` refuses bigger scenes, and the service's lattice pre-check refuses any
scene of more than 50 * max_particles = 1e6 lattice points before building it, so a request
builds at most about a million candidate particles (under a second; FOUND[1] once went
around that pre-check); `max_queued_per_token`
is 1000 so that the 429 (documented anyway) never hides the 201 path in a run: every request
here is the same anonymous owner, as no tokens are configured (401 is not exercised).

Examples per operation: ISPH_FUZZ_EXAMPLES (default 25) for the fast tests, and
ISPH_FUZZ_EXAMPLES_SLOW (default 200) for the `slow` ones (`make test-all`). Schemathesis's
examples and coverage cases come on top of these. Deadlines are off and the too_slow health
check is suppressed, as one request can build particles.

The app and its schema are made at import (collection) time, as `@schema.parametrize()` needs
the schema then (the lazy `schemathesis.pytest.from_fixture` fails under pytest 9.2): that is an
empty SQLite file in a temporary directory, removed when the interpreter exits, and one GET of
the schema. The seeded job is made by a module fixture, before any fuzzing.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from engine import load_scene, run
from engine.presets import PRESETS, preset_parameters
from service.app import create_app
from service.settings import Settings

FAST_EXAMPLES = int(os.environ.get("ISPH_FUZZ_EXAMPLES", "25"))
SLOW_EXAMPLES = int(os.environ.get("ISPH_FUZZ_EXAMPLES_SLOW", "200"))
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]
FUZZ_SETTINGS = {"deadline": None, "suppress_health_check": [HealthCheck.too_slow]}

SEED_REQUEST = {"preset": "bridge_washout", "parameters": {"dx": 0.5, "girder": "bearing", "t_end": 0.03}}
BODY = "girder"

_DATA = tempfile.TemporaryDirectory(prefix="isph-fuzz-")
SETTINGS = Settings(
    data_dir=Path(_DATA.name),
    workers=0,
    max_particles=20_000,
    max_t_end=5.0,
    max_queued_per_token=1000,
)
APP = create_app(SETTINGS)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)
job_schema = schema.include(path_regex=r"\{job_id\}")
history_schema = schema.include(path="/jobs/{job_id}/results/bodies/{name}")


@pytest.fixture(scope="module", autouse=True)
def seeded_job() -> str:
    """A finished job with a results store: submitted through the API, then run here."""
    client = TestClient(APP)
    answer = client.post("/jobs", json=SEED_REQUEST)
    assert answer.status_code == 201, answer.text
    job_id = answer.json()["id"]
    store = APP.state.services.store
    job = store.claim_next()
    assert job is not None and job.id == job_id, "the seeded job must be the only one queued"
    summary = run(load_scene(job.scene), out=SETTINGS.job_dir(job_id))
    assert summary.status == "complete", summary.error
    message = f"complete: {summary.steps} steps to t = {summary.t:.4g} s"
    store.finish(job_id, "successful", message, summary.as_dict(), sim_time=summary.t, step=summary.steps)
    assert client.get(f"/jobs/{job_id}/results/bodies").json() == {"bodies": [BODY]}
    return job_id


def _fuzz(target, max_examples: int, seeded: bool = False, body: bool = False):
    """A schemathesis test over `target`'s operations; `seeded` points job_id at the seeded job."""

    @settings(max_examples=max_examples, **FUZZ_SETTINGS)
    @target.parametrize()
    def test(case, seeded_job):
        if seeded:
            case.path_parameters["job_id"] = seeded_job
        if body:
            case.path_parameters["name"] = BODY
        case.call_and_validate(checks=CHECKS)

    return test


test_fuzz_any = _fuzz(schema, FAST_EXAMPLES)
test_fuzz_seeded_job = _fuzz(job_schema, FAST_EXAMPLES, seeded=True)
test_fuzz_seeded_history = _fuzz(history_schema, FAST_EXAMPLES, seeded=True, body=True)
test_fuzz_any_thorough = pytest.mark.slow(_fuzz(schema, SLOW_EXAMPLES))
test_fuzz_seeded_job_thorough = pytest.mark.slow(_fuzz(job_schema, SLOW_EXAMPLES, seeded=True))
test_fuzz_seeded_history_thorough = pytest.mark.slow(
    _fuzz(history_schema, SLOW_EXAMPLES, seeded=True, body=True)
)


# --- real presets, fuzzed parameter values ----------------------------------------

ANY_VALUE = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=12),
)


def _near(spec) -> st.SearchStrategy:
    """Values of the parameter's own type, mostly around its default."""
    if spec.type is bool:
        return st.booleans()
    if spec.type is int:
        return st.integers(-2, 4)
    if spec.type is str:
        return st.sampled_from([spec.default, "", "none"]) if spec.default else st.text(max_size=8)
    scale = abs(spec.default) if isinstance(spec.default, float) and spec.default != 0 else 1.0
    return st.floats(-2 * scale, 4 * scale, allow_nan=False) | st.sampled_from([0.0, scale / 3, 2 * scale])


@st.composite
def preset_requests(draw) -> dict:
    name = draw(st.sampled_from(sorted(PRESETS)))
    specs = draw(st.lists(st.sampled_from(preset_parameters(name)), max_size=4, unique_by=lambda s: s.name))
    return {"preset": name, "parameters": {s.name: draw(_near(s) | ANY_VALUE) for s in specs}}


# Requests the fuzzer found a 5xx for, kept as explicit examples (they run in every tier).
FOUND = [
    # t_end above the limit, then a scene that builds no particles: 500 SceneError from /estimate
    {"preset": "hydrostatic_tank", "parameters": {"dx": 10.0, "t_end": 10.0}},
    # t_end (length / 2) above the limit, so /estimate skips the lattice bound: 500 MemoryError
    # (a lattice of 1e15 points, 8 PB, which no machine can allocate, so this fails at once)
    {"preset": "taylor_green", "parameters": {"length": 1.0e6}},
    # a huge force makes the time step 0: 500 ZeroDivisionError from /estimate and /jobs
    {"preset": "poiseuille", "parameters": {"force": 1.0e200}},
]


def _preset_test(max_examples: int):
    @pytest.mark.parametrize("path", ["/estimate", "/jobs"])
    @settings(max_examples=max_examples, **FUZZ_SETTINGS)
    @given(request=preset_requests())
    @example(request=FOUND[0])
    @example(request=FOUND[1])
    @example(request=FOUND[2])
    def test(path, request):
        schema[path]["POST"].Case(body=request, media_type="application/json").call_and_validate(
            checks=CHECKS
        )

    return test


test_preset_requests = _preset_test(FAST_EXAMPLES)
test_preset_requests_thorough = pytest.mark.slow(_preset_test(SLOW_EXAMPLES))


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_preset_description(name):
    schema["/presets/{name}"]["GET"].Case(path_parameters={"name": name}).call_and_validate(checks=CHECKS)
