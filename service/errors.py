"""Every error is a JSON body (RFC 9457 problem details) naming the field and the reason."""

from __future__ import annotations

import logging
import re

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

log = logging.getLogger("isph.service")

TITLES = {
    400: "Bad request",
    401: "Unauthorized",
    404: "Not found",
    405: "Method not allowed",
    409: "Conflict",
    410: "Gone",
    413: "Content too large",
    422: "Unprocessable content",
    429: "Too many requests",
    500: "Internal server error",
}


HTTP_METHODS = {"GET", "PUT", "POST", "DELETE", "OPTIONS", "HEAD", "PATCH", "TRACE"}


class Problem(BaseModel):
    """An error: `detail` says what went wrong; `field` and `limit` name the culprit."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str
    field: str | None = Field(None, description="the request field at fault, as a dotted path")
    limit: str | None = Field(None, description="the service limit that refused the request")
    limit_value: float | None = None


class ApiError(Exception):
    def __init__(
        self,
        status: int,
        detail: str,
        field: str | None = None,
        limit: str | None = None,
        limit_value: float | None = None,
        headers: dict | None = None,
    ) -> None:
        super().__init__(detail)
        self.problem = Problem(
            title=TITLES.get(status, "Error"),
            status=status,
            detail=detail,
            field=field,
            limit=limit,
            limit_value=limit_value,
        )
        self.headers = headers


# RFC 9457's media type for problem details.
PROBLEM_MEDIA_TYPE = "application/problem+json"
PROBLEM_CONTENT = {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}


def problem_response(problem: Problem, headers: dict | None = None) -> JSONResponse:
    return JSONResponse(
        problem.model_dump(exclude_none=True),
        status_code=problem.status,
        headers=headers,
        media_type=PROBLEM_MEDIA_TYPE,
    )


def error_responses(*codes: int) -> dict:
    """OpenAPI `responses` entries for the given status codes (the Problem schema is added
    to the components by service.app._openapi)."""
    return {code: {"description": TITLES.get(code, "Error"), "content": PROBLEM_CONTENT} for code in codes}


# What pydantic names each member of a union it tried, as the last part of an error's loc.
_UNION_MEMBERS = {"float": "a number", "int": "a number", "bool": "true/false", "str": "text", "none": "null"}
_JSON_TYPES = {dict: "an object", list: "a list", str: "text", bool: "true/false", int: "a number"}


def _union_as_one(errors: list[dict]) -> list[dict]:
    """The errors of a value refused by every member of a union (a preset parameter: a
    number, true or false, text or null) as one error at the value's own field, saying
    what it may be, rather than one per member at `parameters.dx.float` and so on."""
    if len(errors) < 2:
        return errors
    locs = [tuple(error.get("loc", ())) for error in errors]
    head = locs[0][:-1]
    if not head or any(loc[:-1] != head or str(loc[-1]) not in _UNION_MEMBERS for loc in locs):
        return errors
    allowed = list(dict.fromkeys(_UNION_MEMBERS[str(loc[-1])] for loc in locs))
    sent = _JSON_TYPES.get(type(errors[0].get("input")), type(errors[0].get("input")).__name__)
    reason = f"must be {', '.join(allowed[:-1])} or {allowed[-1]}, not {sent}"
    return [{"loc": head, "msg": reason, "type": "union_refused", "input": errors[0].get("input")}]


def split_field(message: str) -> tuple[str | None, str]:
    """'numerics.dx: must be > 0' -> ('numerics.dx', 'must be > 0')."""
    head, sep, rest = message.partition(": ")
    if sep and head and " " not in head.strip():
        return head.strip(), rest
    return None, message


def allowed_methods(request: Request) -> list[str]:
    """Every method the API documents on the request's path, from its OpenAPI paths
    (Starlette's 405 names only the methods of the first route whose path matched, so
    GET /jobs hid behind POST /jobs)."""
    methods: set[str] = set()
    for template, operations in request.app.openapi().get("paths", {}).items():
        pattern = re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template))
        if re.fullmatch(pattern, request.url.path):
            methods |= {m.upper() for m in operations if m.upper() in HTTP_METHODS}
    if "GET" in methods:
        methods.add("HEAD")
    return sorted(methods)


def install(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return problem_response(exc.problem, exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        errors = _union_as_one(list(exc.errors()))
        first = errors[0] if errors else {"loc": (), "msg": "invalid request"}
        kind = first.get("type")
        loc = [str(p) for p in first.get("loc", ())]
        whole_body = loc == ["body"]
        if loc and loc[0] == "body":
            loc = loc[1:]
        field = ".".join(loc) or None
        status = 400 if kind == "json_invalid" else 422
        reason = str(first.get("msg", "invalid")).removeprefix("Value error, ")
        if kind == "json_invalid":  # its loc is the character where the parser stopped, not a field
            field = None
            reason = (
                f"the request body is not valid JSON: {first.get('ctx', {}).get('error', reason)} "
                f"at character {loc[0] if loc else '?'}"
            )
        elif whole_body and kind == "missing":
            reason = 'the request body is empty; send a JSON object, e.g. {"preset": "bridge_washout"}'
        elif whole_body and kind in ("model_attributes_type", "dict_type", "model_type"):
            sent = request.headers.get("content-type") or "none"
            reason = f"the request body must be a JSON object ({reason})"
            if "json" not in sent:
                reason += f"; it came with content-type {sent}: send 'Content-Type: application/json'"
        detail = f"{field}: {reason}" if field else reason
        if len(errors) > 1:
            detail += f" (and {len(errors) - 1} more)"
        return problem_response(Problem(title=TITLES[status], status=status, detail=detail, field=field))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
        headers = getattr(exc, "headers", None)
        allowed = allowed_methods(request) if exc.status_code == 405 else []
        if allowed:
            headers = {**(headers or {}), "Allow": ", ".join(allowed)}
            detail = f"{request.method} is not allowed on {request.url.path}; allowed: {', '.join(allowed)}"
        return problem_response(
            Problem(title=TITLES.get(exc.status_code, "Error"), status=exc.status_code, detail=detail),
            headers,
        )

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return problem_response(
            Problem(title=TITLES[500], status=500, detail=f"internal error: {type(exc).__name__}")
        )
