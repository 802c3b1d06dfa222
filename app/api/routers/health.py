"""Status routes: is the service up and what does it serve (``/healthz``, ``/summary``)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from app.api.deps import State
from app.api.schemas import error_responses

router = APIRouter(tags=["status"])


@router.get("/healthz", responses=error_responses(401))
def healthz(state: State) -> dict[str, Any]:
    """Liveness for robots and load balancers: the model (loaded or why not), its device, and the queue's fill."""
    det = state.detector
    return {
        "ok": True,
        "model_loaded": det is not None,
        "model_error": state.detector_error,
        "text_encoder": det.text_encoder.name if det is not None and hasattr(det.text_encoder, "name") else None,
        "device": str(det.device) if det is not None else None,
        "queue": {"pending": state.queue.pending(), "size": state.queue.size},
    }


@router.get("/summary", responses=error_responses(401))
def summary(state: State) -> dict[str, Any]:
    """The dashboard's header: dataset, model, review progress, viewer link."""
    return {
        "dataset": str(state.source.root),
        "kind": state.source.kind,
        "scenes": len(state.scene_set),
        "model_loaded": state.detector is not None,
        "review": state.store.progress() if state.store is not None else None,
        "viewer_url": state.viewer_url,
    }
