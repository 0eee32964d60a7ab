"""The FastAPI app, made by `create_app(settings)`; `serve()` runs it with uvicorn."""

from __future__ import annotations

import ipaddress
import logging
import os
from contextlib import asynccontextmanager

from fastapi import FastAPI

from engine import __version__

from . import docs_pages, errors
from .auth import load_tokens
from .errors import PROBLEM_MEDIA_TYPE, Problem, problem_response
from .purge import Retention
from .routes import Services, router
from .settings import Settings, ignored_variables
from .store import JobStore
from .worker import LocalExecutor, pid_alive

log = logging.getLogger("isph.service")


class BodySizeLimit:
    """ASGI middleware: a request body above `limit` bytes gets a 413 before the app
    parses it (by Content-Length, or by counting a chunked body as it arrives)."""

    def __init__(self, app, limit: int) -> None:
        self.app = app
        self.limit = limit

    def _too_large(self):
        return problem_response(
            Problem(
                title="Content too large",
                status=413,
                detail=f"request body: larger than this service's limit of {self.limit} bytes",
                limit="max_request_bytes",
                limit_value=self.limit,
            )
        )

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] not in ("POST", "PUT", "PATCH"):
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.limit:
            return await self._too_large()(scope, receive, send)
        chunks, size, more = [], 0, True
        while more:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return await self.app(scope, _once(message, receive), send)
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                return await self._too_large()(scope, receive, send)
            chunks.append(chunk)
            more = message.get("more_body", False)
        whole = {"type": "http.request", "body": b"".join(chunks), "more_body": False}
        return await self.app(scope, _once(whole, receive), send)


class HeadAsGet:
    """ASGI middleware: HEAD answers as GET would, without the body (RFC 9110 9.3.2), so
    that `curl -I` finds a store's size and entity tag; FastAPI routes GET only."""

    def __init__(self, app) -> None:
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "HEAD":
            return await self.app(scope, receive, send)
        ended = False

        async def headers_only(message):
            nonlocal ended
            if message["type"] == "http.response.start":
                return await send(message)
            if message["type"] == "http.response.body" and not ended:
                ended = True  # the rest of a streamed body is dropped
                return await send({"type": "http.response.body", "body": b"", "more_body": False})

        return await self.app(dict(scope, method="GET"), receive, headers_only)


def _executor(settings: Settings, store: JobStore):
    """The executor the settings ask for: dask, local worker processes, or none (workers = 0)."""
    if settings.executor == "dask":
        from .dask_executor import DaskExecutor

        return DaskExecutor(settings, store)
    return LocalExecutor(settings, store) if settings.workers > 0 else None


def _once(message: dict, receive):
    """A receive callable that gives `message` first, then defers to `receive`."""
    pending = [message]

    async def replay():
        return pending.pop() if pending else await receive()

    return replay


def create_app(settings: Settings | None = None, start_executor: bool = True) -> FastAPI:
    """The service. With `start_executor` (and settings.workers > 0) a dispatcher runs
    accepted jobs in worker processes while the app lives."""
    settings = settings or Settings()
    for name in ignored_variables(os.environ):
        log.warning(
            "%s is not a setting of this service and is ignored (service/settings.py lists them)", name
        )
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    store = JobStore(settings.database)
    tokens = load_tokens(settings.tokens, settings.tokens_file)
    executor = _executor(settings, store) if start_executor else None
    retention = Retention(store, settings, pid_alive) if start_executor and settings.keep_days else None

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if executor is not None:
            executor.start()
        if retention is not None:
            retention.start()
        yield
        if retention is not None:
            retention.stop()
        if executor is not None:
            executor.stop()

    app = FastAPI(
        title="isph-washout job service",
        version=__version__,
        description=(
            "Queue tsunami bridge-washout simulations, follow their progress and read the girder's "
            "force and displacement histories from each job's Zarr store. Job states follow OGC API - "
            "Processes 1.0. Errors are JSON problem details naming the field and the reason."
        ),
        lifespan=lifespan,
        docs_url=None,  # docs_pages serves them without a CDN
        redoc_url=None,
    )
    app.openapi = lambda: _openapi(app)
    app.state.services = Services(settings=settings, store=store, tokens=tokens, executor=executor)
    errors.install(app)
    docs_pages.install(app)
    app.include_router(router)
    app.add_middleware(BodySizeLimit, limit=settings.max_request_bytes)
    app.add_middleware(HeadAsGet)
    return app


def _openapi(app: FastAPI) -> dict:
    """The OpenAPI schema, with every 422 documented as the problem details the service
    actually sends (FastAPI documents its own validation-error shape by default)."""
    if app.openapi_schema is None:
        from fastapi.openapi.utils import get_openapi

        schema = get_openapi(
            title=app.title, version=app.version, description=app.description, routes=app.routes
        )
        problem = {"$ref": "#/components/schemas/Problem"}
        for operations in schema["paths"].values():
            for operation in operations.values():
                answer = operation.get("responses", {}).get("422")
                if answer is not None:
                    answer["content"] = {PROBLEM_MEDIA_TYPE: {"schema": problem}}
                    answer["description"] = "Unprocessable content: the field at fault and the reason"
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        components.setdefault(
            "Problem", Problem.model_json_schema(ref_template="#/components/schemas/{model}")
        )
        for name in ("HTTPValidationError", "ValidationError"):
            components.pop(name, None)
        app.openapi_schema = schema
    return app.openapi_schema


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def serve(settings: Settings) -> None:
    """Run the service with uvicorn (blocking). Refuses a non-loopback address without tokens."""
    import uvicorn

    try:
        tokens = load_tokens(settings.tokens, settings.tokens_file)
    except ValueError as exc:  # a short or malformed token, an unreadable tokens file
        raise SystemExit(f"error: {exc}") from None
    if tokens.open and not is_loopback(settings.host):
        raise SystemExit(
            f"error: no bearer tokens are configured, so the service only listens on loopback, not on "
            f"{settings.host}; set ISPH_TOKENS or ISPH_TOKENS_FILE (see `isph token`)"
        )
    lock = _hold_data_dir(settings)  # noqa: F841 - held while the service runs
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    app = create_app(settings)
    # Without a timeout, uvicorn waits for every open connection before it shuts the app
    # down: a client following a job's event stream would hold a stopped service (no longer
    # listening, its jobs still running, none re-queued) until that job ended.
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_level="info",
        log_config=_timestamped_log_config(),
        timeout_graceful_shutdown=settings.shutdown_grace_seconds,
    )


def _hold_data_dir(settings: Settings):
    """The data directory's lock, held by the one service whose local workers run its jobs
    (an open file, closed when the process ends however it ends; job processes do not
    inherit it). A second `isph serve` on the same directory ran its jobs too, each taking
    its share of cores the other's jobs already had, with nothing said."""
    if settings.executor != "local" or settings.workers == 0:
        return None  # Dask runs the jobs; a queue-only service runs none
    import fcntl

    settings.data_dir.mkdir(parents=True, exist_ok=True)
    path = settings.data_dir / "service.lock"
    handle = open(path, "a+")  # noqa: SIM115 - kept open for the life of the process
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        raise SystemExit(
            f"error: {settings.data_dir} is in use by another service ({holder}) that runs its jobs; "
            "stop it first, or give this one its own ISPH_DATA_DIR"
        ) from None
    handle.truncate(0)
    handle.write(f"pid {os.getpid()}, port {settings.port}\n")
    handle.flush()
    return handle


def _timestamped_log_config() -> dict:
    """uvicorn's logging, with the time in front of its lines as in the service's own
    (its access and error lines had none, so they could not be put beside a job's events)."""
    import copy

    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    for formatter in config["formatters"].values():
        formatter["fmt"] = "%(asctime)s " + formatter["fmt"]
    return config
