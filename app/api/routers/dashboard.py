"""The browser dashboard at ``/``: one HTML page whose script calls the API (its files are in ``static/``)."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, Response

STATIC = Path(__file__).resolve().parents[3] / "static"

router = APIRouter()


@router.get("/", include_in_schema=False)
def index() -> Response:
    """The dashboard page; left out of the OpenAPI document, as it is for people, not clients."""
    return Response((STATIC / "index.html").read_bytes(), media_type="text/html")
