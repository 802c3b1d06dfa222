"""The FastAPI application: scenes, detection, reachability, review, export, and the dashboard.

This module builds the app; the routes live in :mod:`app.api.routers` (one router a resource) and
reach the shared :class:`~app.api.state.ServiceState` through :data:`app.api.deps.State`.

All model work goes through one bounded :class:`~app.api.job_queue.JobQueue`; a full queue is a
503 with ``Retry-After``. Uploads are capped (``max_upload`` bytes, counted as they arrive), and
when a token is configured every API call needs ``Authorization: Bearer <token>`` (compared in
constant time). The dashboard (``static/``) is served at ``/``.
"""

from __future__ import annotations

import re

from fastapi import FastAPI, Request
from starlette.exceptions import HTTPException as StarletteHTTPException
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from app.api.job_queue import QueueFull
from app.api.middleware import BodyLimit, require_token
from app.api.routers import dashboard, detect, health, reach, review, scenes
from app.api.state import DEFAULT_MAX_UPLOAD, ServiceState
from model.errors import InputError

__all__ = ["DEFAULT_MAX_UPLOAD", "ServiceState", "create_app"]


async def _input_error(_: Request, exc: InputError) -> JSONResponse:
    """Bad input found past validation (a capture, a prompt the model refuses) is the client's: a 422."""
    return JSONResponse({"detail": str(exc)}, status_code=422)


async def _busy(_: Request, exc: QueueFull) -> JSONResponse:
    """A full model queue is a 503 telling the client when to retry."""
    return JSONResponse({"detail": str(exc)}, status_code=503, headers={"Retry-After": str(exc.retry_after)})


async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    """FastAPI's own answer, except that a 405 lists every method the path has in ``Allow``.

    GET and POST of one path are separate routes, and Starlette's 405 names only the first one's.
    """
    headers = dict(getattr(exc, "headers", None) or {})
    if exc.status_code == 405:
        path = request.url.path
        methods = {m.upper() for template, item in request.app.openapi()["paths"].items()
                   if re.fullmatch(re.sub(r"\{[^/]+\}", "[^/]+", template), path) for m in item}
        if methods:
            headers["Allow"] = ", ".join(sorted(methods))
    return JSONResponse({"detail": exc.detail}, status_code=exc.status_code, headers=headers or None)


def create_app(state: ServiceState) -> FastAPI:
    """The service for ``state``: every router, the token check, the upload limit, and the dashboard when ``static/`` exists.

    Each call builds a fresh app holding ``state`` on ``app.state.service``, so tests, the viewer
    and ``lgrasp6d serve`` can each run their own.
    """
    app = FastAPI(
        title="LGrasp6D Studio API",
        description="Language-driven 6-DoF grasp detection. Poses are 4x4 in the camera frame (x right, y down, z forward), metres.",
        version="1",
    )
    app.state.service = state
    app.middleware("http")(require_token)
    app.add_exception_handler(InputError, _input_error)
    app.add_exception_handler(QueueFull, _busy)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    for router in (health.router, scenes.router, detect.router, reach.router, review.router):
        app.include_router(router)
    if dashboard.STATIC.is_dir():
        app.mount("/static", StaticFiles(directory=dashboard.STATIC), name="static")
        app.include_router(dashboard.router)
    app.add_middleware(BodyLimit, limit=state.max_upload)  # added last, so it is outermost: it sees every byte first
    return app
