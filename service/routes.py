"""The HTTP endpoints. Handlers are plain functions over the app's `Services`."""

from __future__ import annotations

import asyncio
import json
import logging
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from email.utils import formatdate
from pathlib import Path
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, Header, Query, Request
from fastapi.responses import FileResponse, Response, StreamingResponse
from starlette.background import BackgroundTask

from engine import __version__
from engine.estimate import format_seconds
from engine.presets import PRESETS, applies_note, case_parameters, preset_parameters
from engine.workers import busy_machine_note

from . import results, sweeps
from .auth import TokenTable
from .errors import ApiError, error_responses, split_field
from .purge import NotPurgeable, describe, purge_job
from .queue import QueueView, queue_view
from .schemas import (
    BodyHistory,
    BodyList,
    Diagnostics,
    EstimateResponse,
    Health,
    JobInfo,
    JobList,
    JobRequest,
    Link,
    ParameterInfo,
    PlotList,
    PresetInfo,
    PresetList,
    PresetSummary,
    StationHistory,
    Status,
    SweepCase,
    SweepInfo,
    SweepList,
    SweepRequest,
    SweepSummary,
    iso,
)
from .store import STATUSES, IdempotencyConflict, Job, JobStore, QueueFull, Sweep
from .submit import Resolved, assess, build_scene, request_digest, resolve
from .sweep_convergence import convergence_studies, describe_studies
from .worker import pid_alive

log = logging.getLogger("isph.service")


@dataclass
class Services:
    settings: object
    store: JobStore
    tokens: TokenTable
    executor: object | None
    responses: results.ResponseCache = field(default_factory=results.ResponseCache)


def services(request: Request) -> Services:
    return request.app.state.services


def owner(
    request: Request,
    authorization: Annotated[str | None, Header(description="`Bearer TOKEN`")] = None,
) -> str:
    """The owner of the request's bearer token (401 if it has none or a wrong one)."""
    tokens = services(request).tokens
    token = None
    if authorization is not None:
        scheme, _, value = authorization.partition(" ")
        if scheme.lower() == "bearer":
            token = value.strip()
    who = tokens.owner_of(token)
    if who is None:
        raise ApiError(
            401,
            "authorization: a valid bearer token is required (header `Authorization: Bearer TOKEN`)",
            field="authorization",
            headers={"WWW-Authenticate": 'Bearer realm="isph"'},
        )
    return who


Owner = Annotated[str, Depends(owner)]
Svc = Annotated[Services, Depends(services)]
AUTH = (401,)
router = APIRouter()

_TYPE_NAMES = {float: "number", int: "integer", bool: "boolean", str: "string"}


# --- helpers --------------------------------------------------------------------


def job_info(job: Job, base: str = "", queue: QueueView | None = None) -> JobInfo:
    """The job's state; with `queue` (service_queue), a queued job's place in it."""
    href = f"{base}/jobs/{job.id}"
    links = [
        Link(href=href, rel="self", title="this job"),
        Link(href=f"{href}/events", rel="monitor", type="text/event-stream", title="progress events"),
        Link(
            href=f"{href}/scene",
            rel="describedby",
            title="the scene it runs (POST it to /jobs to run it again)",
        ),
    ]
    if job.purged is None:
        links += _result_links(job, href)
    if job.sweep_id is not None:
        links.append(Link(href=f"{base}/sweeps/{job.sweep_id}", rel="up", title="the sweep of this job"))
    return JobInfo(
        id=job.id,
        jobID=job.id,
        processID=job.preset or "scene",
        status=job.status,
        message=job.message,
        progress=int(round(job.progress)),
        created=iso(job.created),
        started=iso(job.started),
        finished=iso(job.finished),
        updated=iso(job.updated),
        sim_time=job.sim_time,
        t_end=job.t_end,
        step=job.step,
        resumes=job.resumes,
        resumed_from=job.resumed_from,
        parameters=job.parameters,
        estimate=job.estimate,
        summary=job.summary,
        sweep_id=job.sweep_id,
        queue_position=queue.ahead.get(job.id) if queue is not None else None,
        expected_start_seconds=queue.start_in.get(job.id) if queue is not None else None,
        purged=iso(job.purged),
        links=links,
    )


def _result_links(job: Job, href: str) -> list[Link]:
    """The links to a job's results (none once purged)."""
    links = [
        Link(href=f"{href}/results/diagnostics", rel="results", title="diagnostics"),
        Link(href=f"{href}/results/store.zip", rel="results", type="application/zip", title="results store"),
        Link(
            href=f"{href}/results/report.html",
            rel="results",
            type="text/html",
            title="report: one page of the job",
        ),
    ]
    for body in (job.scene or {}).get("bodies", []):
        links.append(
            Link(
                href=f"{href}/results/bodies/{body['name']}?quantity=force",
                rel="results",
                title=f"force on {body['name']}",
            )
        )
    scene = job.scene or {}
    for kind, title in (("gauges", "water level at the gauges"), ("probes", "pressure at the probes")):
        if scene.get(kind):
            links.append(Link(href=f"{href}/results/{kind}", rel="results", title=title))
    return links


def service_queue(svc: Services) -> QueueView | None:
    """Every running and queued job of the service as list scheduling on its workers
    (service/queue.py); None where it does not run its jobs itself (dask, no workers)."""
    workers = svc.settings.workers
    if svc.settings.executor != "local" or workers < 1:
        return None
    running, _ = svc.store.list(None, status=["running"], limit=-1)
    queued, _ = svc.store.list(None, status=["accepted"], limit=-1)
    return queue_view(running, queued, workers, time.time())


def find_job(svc: Services, job_id: str, who: str) -> Job:
    job = svc.store.get(job_id, owner=who)
    if job is None:
        raise ApiError(404, f"job_id: no job {job_id!r}", field="job_id")
    return job


def _results_error(exc: results.ResultsNotFound) -> ApiError:
    text = str(exc)
    field = next((name for name in ("body", "gauges", "probes") if text.startswith(f"{name}:")), None)
    return ApiError(404, text, field=field)


def _window(t_start: float | None, t_end: float | None) -> None:
    if t_start is not None and t_end is not None and t_end < t_start:
        raise ApiError(422, f"t_end: {t_end} s is before t_start = {t_start} s", field="t_end")


TimeStart = Annotated[float | None, Query(description="first time to return, s", allow_inf_nan=False)]
TimeEnd = Annotated[float | None, Query(description="last time to return, s", allow_inf_nan=False)]
Format = Annotated[Literal["json", "csv"], Query(description="json or csv")]
EVENT_SCHEMA = {
    "type": "object",
    "description": "one server-sent event: `progress` while the job is queued or runs, then one `end`; "
    "`data` is the job (as GET /jobs/{job_id}) in JSON",
    "properties": {"event": {"type": "string", "enum": ["progress", "end"]}, "data": {"type": "string"}},
    "required": ["event", "data"],
}
CSV = {"content": {"text/csv": {"schema": {"type": "string"}}}, "description": "CSV, when format=csv"}


# --- jobs -----------------------------------------------------------------------


@router.post(
    "/jobs",
    status_code=201,
    response_model=JobInfo,
    responses={200: {"model": JobInfo, "description": "an idempotent replay: the job made before"}}
    | error_responses(400, 409, 413, 422, 429, *AUTH),
    summary="Submit a job (a preset with parameters, or a scene)",
)
def submit_job(
    body: JobRequest,
    request: Request,
    response: Response,
    svc: Svc,
    who: Owner,
    idempotency_key: Annotated[
        str | None, Header(max_length=200, description="retrying with the same key returns the same job")
    ] = None,
) -> JobInfo:
    digest = request_digest(body)
    if idempotency_key is not None:
        job = _replay(svc, who, idempotency_key, digest, response)
        if job is not None:
            return job_info(job, queue=service_queue(svc))
    resolved = resolve(body, svc.settings)
    try:
        job, created = svc.store.create(
            who,
            resolved.scene.model_dump(mode="json"),
            resolved.scene.t_end,
            digest,
            preset=body.preset,
            parameters=body.parameters if body.preset is not None else None,
            estimate=resolved.estimate.as_dict(),
            idempotency_key=idempotency_key,
            max_active=svc.settings.max_queued_per_token,
        )
    except IdempotencyConflict:
        raise _conflict() from None
    except QueueFull:
        raise _queue_full(svc) from None
    if not created:
        response.status_code = 200
    response.headers["Location"] = f"/jobs/{job.id}"
    return job_info(job, queue=service_queue(svc))


def _queue_full(svc: Services, active: int | None = None, adding: int = 1) -> ApiError:
    limit = svc.settings.max_queued_per_token
    if adding == 1:
        detail = (
            f"jobs: this token already has {limit} jobs queued or running, the service's limit; "
            "wait for one to finish or dismiss one"
        )
    else:
        detail = (
            f"jobs: this token has {active} jobs queued or running, and the sweep's {adding} cases would "
            f"take it above the service's limit of {limit}; wait for jobs to finish, dismiss some, or "
            "sweep fewer cases"
        )
    return ApiError(
        429, detail, limit="max_queued_per_token", limit_value=limit, headers={"Retry-After": "30"}
    )


def _conflict() -> ApiError:
    return ApiError(
        409,
        "idempotency-key: this key was used before for a different request; use a new key",
        field="idempotency-key",
    )


def _replay(svc: Services, who: str, key: str, digest: str, response: Response) -> Job | None:
    job = svc.store.by_idempotency_key(who, key)
    if job is None:
        return None
    if job.request_digest != digest:
        raise _conflict()
    response.status_code = 200
    response.headers["Location"] = f"/jobs/{job.id}"
    return job


@router.get("/jobs", response_model=JobList, responses=error_responses(422, *AUTH), summary="List your jobs")
def list_jobs(
    svc: Svc,
    who: Owner,
    status: Annotated[list[Status] | None, Query(description="only jobs in these states")] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> JobList:
    jobs, total = svc.store.list(who, status=status, limit=limit, offset=offset)
    query = "".join(f"&status={s}" for s in status or [])
    links = _page_links("/jobs", limit, offset, total, query)
    queue = service_queue(svc) if any(j.status == "accepted" for j in jobs) else None
    listed = [job_info(j, queue=queue) for j in jobs]
    return JobList(jobs=listed, total=total, limit=limit, offset=offset, links=links)


def _page_links(path: str, limit: int, offset: int, total: int, query: str = "") -> list[Link]:
    links = [Link(href=f"{path}?limit={limit}&offset={offset}{query}", rel="self")]
    if offset + limit < total:
        links.append(Link(href=f"{path}?limit={limit}&offset={offset + limit}{query}", rel="next"))
    if offset > 0:
        links.append(Link(href=f"{path}?limit={limit}&offset={max(0, offset - limit)}{query}", rel="prev"))
    return links


@router.get(
    "/jobs/{job_id}",
    response_model=JobInfo,
    responses=error_responses(404, *AUTH),
    summary="A job: its state, progress, place in the queue, estimate, summary and links",
)
def get_job(job_id: str, svc: Svc, who: Owner) -> JobInfo:
    job = find_job(svc, job_id, who)
    return job_info(job, queue=service_queue(svc) if job.status == "accepted" else None)


@router.delete(
    "/jobs/{job_id}",
    response_model=JobInfo,
    responses=error_responses(404, 409, *AUTH),
    summary="Dismiss a job: a queued one never runs; a running one stops within seconds, keeping its rows "
    "(with purge=true: remove a finished job's results)",
)
def dismiss_job(
    job_id: str,
    svc: Svc,
    who: Owner,
    purge: Annotated[
        bool,
        Query(
            description="remove a finished job's results (its folder) to give their disk back, keeping its "
            "record; its results then answer 410. A queued or running job is refused (409): dismiss it first"
        ),
    ] = False,
) -> JobInfo:
    job = find_job(svc, job_id, who)
    if purge:
        try:
            purged = purge_job(svc.store, svc.settings.job_dir(job.id), job, pid_alive)
        except NotPurgeable as exc:
            raise ApiError(409, f"job_id: {exc}", field="job_id") from None
        if purged.freed_bytes:
            log.info("job %s purged by its owner: %s", job.id, describe(purged))
        return job_info(purged.job)
    _dismiss(svc, job)
    return job_info(find_job(svc, job_id, who))


def _dismiss(svc: Services, job: Job, how: str = "by its owner") -> None:
    """Dismiss a job; a finished one keeps how it had ended in its message."""
    if job.status == "dismissed":
        return
    if job.active:
        where = f" at t = {job.sim_time:.4g} s" if job.status == "running" else ""
        message = f"dismissed {how} while {job.status}{where}"
    else:
        message = f"dismissed {how} after it had ended {job.status}: {job.message}"
    svc.store.dismiss(job.id, message)


@router.get(
    "/jobs/{job_id}/events",
    responses={200: {"content": {"text/event-stream": {"schema": EVENT_SCHEMA}}}}
    | error_responses(404, *AUTH),
    response_class=StreamingResponse,
    summary="Server-sent events: the job's state whenever it changes, until it ends",
)
async def job_events(job_id: str, request: Request, svc: Svc, who: Owner):
    find_job(svc, job_id, who)

    async def stream():
        last = None
        while True:
            job = await asyncio.to_thread(svc.store.get, job_id, who)
            if job is None:
                return
            info = job_info(job).model_dump(mode="json")
            key = (info["status"], info["progress"], info["message"])
            if key != last:
                last = key
                event = "end" if not job.active else "progress"
                yield f"event: {event}\ndata: {json.dumps(info)}\n\n"
            if not job.active or await request.is_disconnected():
                return
            await asyncio.sleep(0.5)

    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})


# --- results --------------------------------------------------------------------


def _job_dir(svc: Services, job_id: str, who: str) -> Path:
    """The job's folder; a purged job's results are gone (410, saying when)."""
    job = find_job(svc, job_id, who)
    if job.purged is not None:
        when = iso(job.purged).isoformat()
        gone = (
            f"job {job.id} never ran and was purged at {when}: it has no results"
            if job.started is None
            else f"job {job.id}'s results were removed at {when} (purged)"
        )
        again = f'GET /jobs/{job.id}/scene and POST it to /jobs as {{"scene": ...}} to compute them again'
        raise ApiError(
            410, f"job_id: {gone}; its record, summary and scene are kept: {again}", field="job_id"
        )
    return svc.settings.job_dir(job.id)


@router.get(
    "/jobs/{job_id}/scene",
    responses=error_responses(404, *AUTH),
    summary="The scene the job runs (engine.scene.Scene as JSON), kept when its results are purged",
)
def job_scene(job_id: str, svc: Svc, who: Owner) -> dict:
    return find_job(svc, job_id, who).scene


@router.get(
    "/jobs/{job_id}/results/bodies",
    response_model=BodyList,
    responses=error_responses(404, 410, *AUTH),
    summary="The bodies (girders) whose histories the job's store holds",
)
def list_bodies(job_id: str, svc: Svc, who: Owner) -> BodyList:
    try:
        return BodyList(bodies=results.body_names(_job_dir(svc, job_id, who)))
    except results.ResultsNotFound as exc:
        raise _results_error(exc) from None


@router.get(
    "/jobs/{job_id}/results/bodies/{name}",
    response_model=BodyHistory,
    responses={200: CSV} | error_responses(404, 410, 422, *AUTH),
    summary="A body's history (read from the job's store, also while it runs)",
)
def body_history(
    job_id: str,
    name: str,
    svc: Svc,
    who: Owner,
    quantity: Annotated[Literal[results.QUANTITIES], Query()] = "force",  # type: ignore[valid-type]
    format: Format = "json",
    t_start: TimeStart = None,
    t_end: TimeEnd = None,
):
    return _history(
        svc,
        job_id,
        who,
        ("body", name, quantity),
        lambda job_dir: results.body_history(job_dir, name, quantity, t_start, t_end),
        results.body_csv,
        format,
        t_start,
        t_end,
    )


def _history(
    svc: Services,
    job_id: str,
    who: str,
    key: tuple,
    read: Callable[[Path], dict],
    to_csv: Callable[[dict], str],
    format: str,
    t_start: float | None,
    t_end: float | None,
) -> Response:
    """A history `read` from the job's folder, as JSON or as CSV (`to_csv`), encoded once
    per version of its store under `key` and the window."""
    _window(t_start, t_end)
    job_dir = _job_dir(svc, job_id, who)

    def make() -> bytes:
        data = read(job_dir)
        return to_csv(data).encode() if format == "csv" else results.encode_json(data)

    return _cached(svc, job_dir, key + (format, t_start, t_end), make, format)


def _cached(svc: Services, job_dir: Path, query: tuple, make, format: str) -> Response:
    """A history response, encoded once per version of the job's store."""
    try:
        payload = svc.responses.get(job_dir, query, make)
    except results.ResultsNotFound as exc:
        raise _results_error(exc) from None
    return Response(payload, media_type="text/csv" if format == "csv" else "application/json")


@router.get(
    "/jobs/{job_id}/results/diagnostics",
    response_model=Diagnostics,
    responses={200: CSV} | error_responses(404, 410, 422, *AUTH),
    summary="The run's diagnostics per recorded step (dt, PPE iterations and residual, density error, ...)",
)
def get_diagnostics(
    job_id: str,
    svc: Svc,
    who: Owner,
    format: Format = "json",
    t_start: TimeStart = None,
    t_end: TimeEnd = None,
):
    return _history(
        svc,
        job_id,
        who,
        ("diagnostics",),
        lambda job_dir: results.diagnostics(job_dir, t_start, t_end),
        results.diagnostics_csv,
        format,
        t_start,
        t_end,
    )


def _add_station_route(kind: str, summary: str) -> None:
    """GET /jobs/{job_id}/results/<kind>: the scene's gauges' water level or its probes'
    pressure (service.results.station_history), JSON or CSV, cached per store version."""

    def history(
        job_id: str,
        svc: Svc,
        who: Owner,
        format: Format = "json",
        t_start: TimeStart = None,
        t_end: TimeEnd = None,
    ):
        return _history(
            svc,
            job_id,
            who,
            (kind,),
            lambda job_dir: results.station_history(job_dir, kind, t_start, t_end),
            results.station_csv,
            format,
            t_start,
            t_end,
        )

    router.add_api_route(
        f"/jobs/{{job_id}}/results/{kind}",
        history,
        methods=["GET"],
        name=f"{kind[:-1]}_history",
        response_model=StationHistory,
        responses={200: CSV} | error_responses(404, 410, 422, *AUTH),
        summary=summary,
    )


_add_station_route("gauges", "The water level at the scene's gauges (m), also while the job runs")
_add_station_route("probes", "The pressure at the scene's probes (Pa), also while the job runs")


@router.get(
    "/jobs/{job_id}/results/plots",
    response_model=PlotList,
    responses=error_responses(404, 410, *AUTH),
    summary="The plots this job's results can give",
)
def list_plots(job_id: str, svc: Svc, who: Owner) -> PlotList:
    from engine.plots import available_plots

    job_dir = _job_dir(svc, job_id, who)
    try:
        names = available_plots(job_dir)
    except FileNotFoundError:
        raise _results_error(results.ResultsNotFound("this job has no results yet")) from None
    links = [
        Link(href=f"/jobs/{job_id}/results/plots/{n}.png", rel="results", type="image/png") for n in names
    ]
    return PlotList(plots=names, links=links)


@router.get(
    "/jobs/{job_id}/results/plots/{name}.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}}}}
    | error_responses(404, 410, *AUTH),
    summary="A plot of the job's results (drawn from its store, also while it runs)",
)
def get_plot(job_id: str, name: str, svc: Svc, who: Owner) -> Response:
    from engine.plots import plot_one

    job_dir = _job_dir(svc, job_id, who)

    def make() -> bytes:
        try:
            return plot_one(job_dir, name).read_bytes()
        except KeyError as exc:
            raise ApiError(404, f"name: {exc.args[0]}", field="name") from None
        except FileNotFoundError:
            raise results.ResultsNotFound("this job has no results yet") from None

    try:
        payload = svc.responses.get(job_dir, ("plot", name), make)
    except results.ResultsNotFound as exc:
        raise _results_error(exc) from None
    return Response(payload, media_type="image/png")


@router.get(
    "/jobs/{job_id}/results/report.html",
    response_class=Response,
    responses={200: {"content": {"text/html": {"schema": {"type": "string"}}}}}
    | error_responses(404, 410, *AUTH),
    summary="One page of the job: its figures and verdicts, run quality, cost against the estimate, "
    "stages and plots (engine/report.py; also while it runs)",
)
def get_report(job_id: str, svc: Svc, who: Owner) -> Response:
    from engine.report import render_report

    job_dir = _job_dir(svc, job_id, who)

    def make() -> bytes:
        try:
            return render_report(job_dir, source=f"job {job_id}").encode()
        except FileNotFoundError:
            raise results.ResultsNotFound("this job has no results yet") from None

    try:
        payload = svc.responses.get(job_dir, ("report",), make)
    except results.ResultsNotFound as exc:
        raise _results_error(exc) from None
    return Response(payload, media_type="text/html; charset=utf-8")


@router.get(
    "/jobs/{job_id}/results/store.zip",
    response_class=FileResponse,
    responses={200: {"content": {"application/zip": {"schema": {"type": "string", "format": "binary"}}}}}
    | {304: {"description": "the copy the client holds (If-None-Match) is the current one"}}
    | error_responses(404, 410, *AUTH),
    summary="The job's whole Zarr store, zipped",
)
def store_zip(
    job_id: str,
    svc: Svc,
    who: Owner,
    if_none_match: Annotated[str | None, Header(description="an ETag of a copy the client holds")] = None,
):
    """Zipped on each request that needs it; the entity tag follows the store's version, so
    a client holding the current copy gets 304 without a zip being made."""
    job_dir = _job_dir(svc, job_id, who)
    tag = results.store_etag(job_dir)
    if tag is not None and if_none_match is not None:
        if tag[0] in [t.strip().removeprefix("W/") for t in if_none_match.split(",")] or if_none_match == "*":
            return Response(status_code=304, headers={"ETag": tag[0]})
    try:
        path = results.zip_store(job_dir)
    except results.ResultsNotFound as exc:
        raise _results_error(exc) from None
    headers = {} if tag is None else {"ETag": tag[0], "Last-Modified": formatdate(tag[1], usegmt=True)}
    return FileResponse(
        path,
        media_type="application/zip",
        filename=f"{job_id}-results.zarr.zip",
        headers=headers,
        background=BackgroundTask(path.unlink, missing_ok=True),
    )


# --- sweeps ---------------------------------------------------------------------


def find_sweep(svc: Services, sweep_id: str, who: str) -> Sweep:
    sweep = svc.store.get_sweep(sweep_id, owner=who)
    if sweep is None:
        raise ApiError(404, f"sweep_id: no sweep {sweep_id!r}", field="sweep_id")
    return sweep


def _peaks(svc: Services, job: Job) -> dict | None:
    """The job's figures for the summary (results.body_peaks), read once per version of
    its store (kept in its record once purged); None while it has none."""
    if job.purged is not None:
        return job.figures
    job_dir = svc.settings.job_dir(job.id)

    def make() -> bytes:
        return results.encode_json(results.body_peaks(job_dir))

    try:
        return json.loads(svc.responses.get(job_dir, ("peaks",), make))
    except results.ResultsNotFound:
        return None


def _summary_rows(svc: Services, sweep: Sweep, jobs: dict[str, Job]) -> list[dict]:
    rows = []
    for number, entry in enumerate(sweep.cases):
        job = jobs[entry["job_id"]]
        case = sweeps.Case(number, entry["name"], entry["parameters"])
        rows.append(sweeps.summary_row(case, job.status, job.sim_time, job.scene, _peaks(svc, job), job.id))
    return rows


def sweep_info(svc: Services, sweep: Sweep, jobs: dict[str, Job], summary: bool = True) -> SweepInfo:
    href = f"/sweeps/{sweep.id}"
    cases = []
    for number, entry in enumerate(sweep.cases):
        job = jobs[entry["job_id"]]
        info = job_info(job)
        cases.append(
            SweepCase(
                case=number,
                name=entry["name"],
                parameters=entry["parameters"],
                left_out=case_parameters(sweep.preset, sweep.parameters, entry["parameters"])[1],
                job_id=job.id,
                status=job.status,
                progress=info.progress,
                message=job.message,
                sim_time=job.sim_time,
                links=info.links,
            )
        )
    own = [jobs[entry["job_id"]] for entry in sweep.cases]
    states = [job.status for job in own]
    rows = _summary_rows(svc, sweep, jobs) if summary else None
    return SweepInfo(
        id=sweep.id,
        preset=sweep.preset,
        status=sweeps.status_of(states),
        progress=int(round(sum(job.progress for job in own) / len(own))),
        counts={status: states.count(status) for status in STATUSES},
        created=iso(sweep.created),
        updated=iso(max([sweep.created] + [job.updated for job in own])),
        parameters=sweep.parameters,
        grid=sweep.grid,
        n_cases=len(own),
        estimated_wall_seconds=sum((job.estimate or {}).get("wall_seconds", 0.0) for job in own),
        cases=cases,
        summary=(
            SweepSummary(
                columns=sweeps.columns(rows),
                units=sweeps.UNITS,
                rows=rows,
                convergence=describe_studies(
                    convergence_studies(
                        rows, [((job.scene or {}).get("numerics") or {}).get("dx", 0.0) for job in own]
                    )
                ),
            )
            if rows is not None
            else None
        ),
        links=[
            Link(href=href, rel="self", title="this sweep"),
            Link(href=f"{href}?format=csv", rel="results", type="text/csv", title="summary table"),
        ],
    )


def _sweep_refusal(exc: ApiError, case: sweeps.Case, source: str, body: SweepRequest) -> ApiError:
    """A case's refusal as the refusal of the whole sweep: the field is where the value
    at fault was given (the case, or the common parameters), the detail names the case."""
    problem = exc.problem
    if problem.field == "preset":
        return exc
    key = (problem.field or "").removeprefix("parameters.")
    # A preset's parameter is refused at the scene field it sets (friction at
    # bodies[0].bearing.friction): the case's parameter of that name is the culprit.
    named = [k for k in case.parameters if key.endswith(f".{k}")]
    if named and key not in case.parameters:
        key = named[0]
    if key and key in case.parameters:
        field = f"grid.{key}" if source == "grid" else f"cases[{case.index}].{key}"
    elif key and key in body.parameters:
        field = f"parameters.{key}"
    else:
        field = "grid" if source == "grid" else f"cases[{case.index}]"
    head, reason = split_field(problem.detail)
    reason = f"{head.removeprefix('parameters.')}: {reason}" if head is not None else reason
    return ApiError(
        problem.status,
        f"case {case.index} ({case.label}): {reason}",
        field=field,
        limit=problem.limit,
        limit_value=problem.limit_value,
        headers=exc.headers,
    )


def _plan_sweep(body: SweepRequest, settings) -> list[tuple[sweeps.Case, JobRequest, Resolved]]:
    """Every case, checked as POST /jobs checks a job, before any job is made."""
    source = "grid" if body.grid is not None else "cases"
    count = sweeps.grid_size(body.grid) if body.grid is not None else len(body.cases)
    if count > settings.max_sweep_cases:
        raise ApiError(
            422,
            f"{source}: the sweep has {count} cases, above this service's limit of "
            f"{settings.max_sweep_cases}; sweep fewer values, or split it into several sweeps",
            field=source,
            limit="max_sweep_cases",
            limit_value=settings.max_sweep_cases,
        )
    planned, left_out = [], []
    for case in sweeps.expand(body.grid, body.cases):
        values, dropped = case_parameters(body.preset, body.parameters, case.parameters)
        left_out.append(dropped)
        request = JobRequest(preset=body.preset, parameters=values)
        try:
            planned.append((case, request, resolve(request, settings)))
        except ApiError as exc:
            raise _sweep_refusal(exc, case, source, body) from None
    unused = sweeps.unused_by_every_case(body.parameters, left_out)
    if unused is not None:
        raise ApiError(422, unused, field=split_field(unused)[0])
    return planned


def _sweep_answer(svc: Services, sweep: Sweep, response: Response, status: int) -> SweepInfo:
    response.status_code = status
    response.headers["Location"] = f"/sweeps/{sweep.id}"
    return sweep_info(svc, sweep, svc.store.sweep_jobs([sweep.id]))


@router.post(
    "/sweeps",
    status_code=201,
    response_model=SweepInfo,
    responses={200: {"model": SweepInfo, "description": "an idempotent replay: the sweep made before"}}
    | error_responses(400, 409, 413, 422, 429, *AUTH),
    summary="Submit a parameter sweep: one job per case of a grid or a list, every case checked first",
)
def submit_sweep(
    body: SweepRequest,
    response: Response,
    svc: Svc,
    who: Owner,
    idempotency_key: Annotated[
        str | None, Header(max_length=200, description="retrying with the same key returns the same sweep")
    ] = None,
) -> SweepInfo:
    digest = request_digest(body)
    if idempotency_key is not None:
        sweep = svc.store.sweep_by_idempotency_key(who, idempotency_key)
        if sweep is not None:
            if sweep.request_digest != digest:
                raise _conflict()
            return _sweep_answer(svc, sweep, response, 200)
    planned = _plan_sweep(body, svc.settings)
    cases = [(case.name, case.parameters, resolved.new_job(request)) for case, request, resolved in planned]
    try:
        sweep, created = svc.store.create_sweep(
            who,
            body.preset,
            body.parameters,
            body.grid,
            cases,
            digest,
            idempotency_key=idempotency_key,
            max_active=svc.settings.max_queued_per_token,
        )
    except IdempotencyConflict:
        raise _conflict() from None
    except QueueFull as exc:
        raise _queue_full(svc, exc.active, len(cases)) from None
    return _sweep_answer(svc, sweep, response, 201 if created else 200)


@router.get(
    "/sweeps", response_model=SweepList, responses=error_responses(422, *AUTH), summary="List your sweeps"
)
def list_sweeps(
    svc: Svc,
    who: Owner,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> SweepList:
    found, total = svc.store.list_sweeps(who, limit=limit, offset=offset)
    jobs = svc.store.sweep_jobs([s.id for s in found])
    return SweepList(
        sweeps=[sweep_info(svc, s, jobs, summary=False) for s in found],
        total=total,
        limit=limit,
        offset=offset,
        links=_page_links("/sweeps", limit, offset, total),
    )


@router.get(
    "/sweeps/{sweep_id}",
    response_model=SweepInfo,
    responses={200: CSV} | error_responses(404, 422, *AUTH),
    summary="A sweep: its cases' jobs and the summary table (one row per case; CSV with format=csv)",
)
def get_sweep(sweep_id: str, svc: Svc, who: Owner, format: Format = "json"):
    sweep = find_sweep(svc, sweep_id, who)
    jobs = svc.store.sweep_jobs([sweep.id])
    if format == "csv":
        return Response(sweeps.summary_csv(_summary_rows(svc, sweep, jobs)), media_type="text/csv")
    return sweep_info(svc, sweep, jobs)


@router.delete(
    "/sweeps/{sweep_id}",
    response_model=SweepInfo,
    responses=error_responses(404, *AUTH),
    summary="Dismiss a sweep: every case's job, as DELETE /jobs/{job_id} does",
)
def dismiss_sweep(sweep_id: str, svc: Svc, who: Owner) -> SweepInfo:
    sweep = find_sweep(svc, sweep_id, who)
    # the queued ones first, so that none starts when a running one stops
    for job in sorted(svc.store.sweep_jobs([sweep.id]).values(), key=lambda j: j.status != "accepted"):
        _dismiss(svc, job, "by its owner with its sweep")
    return sweep_info(svc, sweep, svc.store.sweep_jobs([sweep.id]))


# --- presets, estimate, health ------------------------------------------------------


def _description(name: str) -> str:
    return ((PRESETS[name].__doc__ or "").strip().splitlines() or [""])[0]


@router.get(
    "/presets", response_model=PresetList, summary="The presets a job can name, each with a line on it"
)
def list_presets() -> PresetList:
    return PresetList(
        presets=[
            PresetSummary(
                name=n, description=_description(n), links=[Link(href=f"/presets/{n}", rel="describedby")]
            )
            for n in PRESETS
        ]
    )


@router.get(
    "/presets/{name}",
    response_model=PresetInfo,
    responses=error_responses(404),
    summary="A preset: its parameters with defaults, units, bounds and the dimensions they shape",
)
def get_preset(name: str) -> PresetInfo:
    if name not in PRESETS:
        raise ApiError(404, f"name: unknown preset {name!r}; choose from {', '.join(PRESETS)}", field="name")
    params = [
        ParameterInfo(
            name=s.name,
            type=_TYPE_NAMES[s.type],
            default=s.default,
            units=s.units,
            description=s.description,
            dims=list(s.dims),
            needs=None if s.needs is None else {"parameter": s.needs[0], "values": list(s.needs[1])},
        )
        for s in preset_parameters(name)
    ]
    notes = {s.name: applies_note(s) for s in preset_parameters(name)}
    schema = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            p.name: {
                "type": [p.type, "null"] if p.default is None else p.type,
                "default": p.default,
                "description": (f"{p.description} [{p.units}]" if p.units else p.description) + notes[p.name],
            }
            for p in params
        },
    }
    return PresetInfo(name=name, description=_description(name), parameters=params, parameters_schema=schema)


@router.post(
    "/estimate",
    response_model=EstimateResponse,
    responses=error_responses(400, 413, 422, *AUTH),
    summary="Particles, steps, wall time and memory a job would take, from the engine's cost figures",
)
def post_estimate(body: JobRequest, svc: Svc, _who: Owner) -> EstimateResponse:
    # behind a token like /jobs: it builds the scene (work) and tells the queue's state
    scene = build_scene(body)
    cost, refusal = assess(scene, svc.settings, body)
    limits = {
        "max_particles": svc.settings.max_particles,
        "max_t_end": svc.settings.max_t_end,
        "max_steps": svc.settings.max_steps,
    }
    queue = service_queue(svc)
    answer = cost.as_dict()
    answer["warnings"] = answer["warnings"] + _waiting_notes(queue)
    return EstimateResponse(
        **answer,
        within_limits=refusal is None,
        limits=limits,
        refusal=refusal.problem.detail if refusal is not None else None,
        jobs_ahead=queue.running + queue.queued if queue is not None else None,
        expected_wait_seconds=queue.next_start_in if queue is not None else None,
    )


def _waiting_notes(queue: QueueView | None) -> list[str]:
    """What a job submitted now would wait for beyond its own run: the jobs ahead of it,
    and a machine already busy (whose load makes every estimate short)."""
    notes = []
    if queue is not None and queue.next_start_in > 0.0:
        notes.append(
            f"{queue.running} job(s) running and {queue.queued} queued on this service's {queue.workers} "
            f"worker(s): a job submitted now would start in about {format_seconds(queue.next_start_in)}"
        )
    busy = busy_machine_note()
    if busy is not None:
        notes.append(busy)
    return notes


@router.get(
    "/health",
    response_model=Health,
    summary="The service: workers, queue, threads per job, free disk, limits and retention",
)
def health(svc: Svc) -> Health:
    _, queued = svc.store.list(None, status=["accepted"], limit=1)
    _, running = svc.store.list(None, status=["running"], limit=1)
    executor = svc.executor
    alive = executor is not None and executor.alive
    workers = svc.settings.workers
    queue_only = executor is None and svc.settings.executor == "local" and workers == 0
    # a local dispatcher that is alive but fails its turns (a full disk) is degraded too
    error = getattr(executor, "error", None) if executor is not None else None
    busy = executor.busy() if executor is not None else 0
    return Health(
        status="ok" if (alive or queue_only) and error is None else "degraded",
        version=__version__,
        executor=svc.settings.executor,
        executor_error=error,
        workers=workers,
        threads_per_job=(
            # the dispatcher's own count (LocalExecutor.jobs_running), not the live processes
            svc.settings.threads_per_job(
                min((executor.jobs_running() if executor is not None else 0) + 1, max(1, workers))
            )
            if svc.settings.executor == "local"
            else svc.settings.job_threads
        ),
        busy_workers=busy,
        dispatcher_alive=alive,
        queued=queued,
        running=running,
        tokens_required=not svc.tokens.open,
        disk_free_bytes=_disk_free(svc.settings.data_dir),
        keep_days=svc.settings.keep_days,
    )


def _disk_free(path: Path) -> int | None:
    try:
        return shutil.disk_usage(path).free
    except OSError:
        return None
