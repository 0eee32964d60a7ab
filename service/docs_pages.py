"""The interactive API docs (/docs, Swagger UI; /redoc, ReDoc) served from this service.

FastAPI's own pages load their scripts from a CDN, so on a network without internet
(where a coastal authority's service may run) /docs is a blank page. The scripts and
styles come instead from the fastapi-offline package's static folder, mounted at
DOCS_STATIC; the pages are FastAPI's, pointed there."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

DOCS_STATIC = "/docs-static"


def _static_folder() -> Path:
    import fastapi_offline

    return Path(fastapi_offline.__file__).parent / "static"


def install(app: FastAPI) -> None:
    """Serve /docs and /redoc (the app made with docs_url=None, redoc_url=None)."""
    app.mount(DOCS_STATIC, StaticFiles(directory=_static_folder()), name="docs-static")
    redirect = app.swagger_ui_oauth2_redirect_url

    def root(request: Request) -> str:
        return request.scope.get("root_path", "")

    @app.get("/docs", include_in_schema=False)
    def swagger_page(request: Request) -> HTMLResponse:
        base = root(request)
        return get_swagger_ui_html(
            openapi_url=f"{base}{app.openapi_url}",
            title=f"{app.title} - docs",
            oauth2_redirect_url=f"{base}{redirect}",
            swagger_js_url=f"{base}{DOCS_STATIC}/swagger-ui-bundle.js",
            swagger_css_url=f"{base}{DOCS_STATIC}/swagger-ui.css",
            swagger_favicon_url=f"{base}{DOCS_STATIC}/favicon.png",
        )

    @app.get(redirect, include_in_schema=False)
    def swagger_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    @app.get("/redoc", include_in_schema=False)
    def redoc_page(request: Request) -> HTMLResponse:
        base = root(request)
        return get_redoc_html(
            openapi_url=f"{base}{app.openapi_url}",
            title=f"{app.title} - ReDoc",
            redoc_js_url=f"{base}{DOCS_STATIC}/redoc.standalone.js",
            redoc_favicon_url=f"{base}{DOCS_STATIC}/favicon.png",
            with_google_fonts=False,
        )
