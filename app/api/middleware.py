"""The service's guards in front of every route: the bearer token and the upload size limit."""

from __future__ import annotations

import hmac
import json
from collections.abc import Awaitable, Callable

from fastapi import Request, Response
from fastapi.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

OPEN_PATHS = ("/", "/docs", "/openapi.json", "/docs/oauth2-redirect")


async def require_token(request: Request, call_next: Callable[[Request], Awaitable[Response]]) -> Response:
    """HTTP middleware: with a token configured, every API call needs ``Authorization: Bearer <token>``.

    The dashboard, the docs and ``/static/`` stay open (the dashboard asks for the token itself);
    the comparison takes constant time, so the token cannot be guessed byte by byte.
    """
    token = request.app.state.service.token
    if token and request.url.path not in OPEN_PATHS and not request.url.path.startswith("/static/"):
        given = request.headers.get("authorization", "")
        if not hmac.compare_digest(given.encode(), f"Bearer {token}".encode()):
            return JSONResponse({"detail": "missing or wrong bearer token"}, status_code=401, headers={"WWW-Authenticate": "Bearer"})
    return await call_next(request)


class _UploadTooLarge(Exception):
    pass


class BodyLimit:
    """ASGI middleware: count request-body bytes as they arrive; more than ``limit`` is a 413.

    Counting the stream (not only trusting ``Content-Length``) stops a chunked upload from
    filling memory before any endpoint sees it.
    """

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Answer 413 for a declared or streamed body over the limit; pass everything else on."""
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        limit = self.limit
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            return await _send_json(send, 413, {"detail": f"upload of {int(declared)} bytes is more than the {limit} allowed"})
        seen = 0

        async def counted() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise _UploadTooLarge()
            return message

        try:
            await self.app(scope, counted, send)
        except _UploadTooLarge:
            await _send_json(send, 413, {"detail": f"upload is more than the {limit} bytes allowed"})


async def _send_json(send: Send, status: int, body: dict) -> None:
    data = json.dumps(body).encode()
    await send({"type": "http.response.start", "status": status, "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(data)).encode())]})
    await send({"type": "http.response.body", "body": data})
