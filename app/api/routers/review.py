"""Review routes: a person's accept/reject decisions on lifted grasps, progress, and the reviewed export."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException, Query

from annotate.review.export import export_reviewed
from annotate.review.review_queue import review_queue, store_errors_left
from annotate.review.review_store import ACCEPTED, REJECTED, ReviewConflict, ReviewError
from app.api.deps import State, review_store
from app.api.schemas import ExportRequest, ReviewDecision, error_responses
from model.errors import InputError, LGrasp6DError

router = APIRouter(tags=["review"])


@router.get("/scenes/{scene_id}/objects/{obj}/review", responses=error_responses(401, 404, 422))
def review_get(state: State, scene_id: str, obj: int) -> dict[str, Any]:
    """The lifted grasps of one object with their current decision, and the decision ids to send back as ``expected``."""
    rows = review_store(state).grasps(scene_id, obj)
    if not rows:
        raise HTTPException(404, f"no lifted grasps for {scene_id} object {obj}")
    return {"grasps": [{"index": g.idx, "status": g.status, "reason": g.reason, "reviewer": g.reviewer, "at": g.at,
                        "decision_id": g.decision_id, "width": g.width, "pose": g.pose.tolist(),
                        "doubt": g.doubt, "reasons": list(g.reasons)} for g in rows]}


@router.get("/review/queue", responses=error_responses(401, 404, 422))
def review_queue_get(state: State, scene: str | None = None, limit: int = Query(100, ge=1, le=10000)) -> dict[str, Any]:
    """The grasps waiting for review, most doubtful first (the viewer's and ``lgrasp6d review --queue``'s order),
    and the wrong labels expected among all of them."""
    store = review_store(state)
    left = store_errors_left(store, scene)
    return {"waiting": left.waiting, "expected_errors": round(left.expected, 3),
            "queue": [e.to_json() for e in review_queue(store, scene, None, limit)]}


@router.post("/scenes/{scene_id}/objects/{obj}/review", responses=error_responses(400, 401, 404, 409, 422))
def review_post(state: State, scene_id: str, obj: int, body: ReviewDecision) -> dict[str, Any]:
    """Accept and reject grasps by index; a 409 when someone decided one of them since ``expected`` was read."""
    store = review_store(state)
    if set(body.accept) & set(body.reject):
        raise InputError(f"grasps {sorted(set(body.accept) & set(body.reject))} are both accepted and rejected")
    try:
        ids = []
        if body.accept:
            ids += store.decide(scene_id, obj, body.accept, ACCEPTED, body.reviewer, expected=body.expected)
        if body.reject:
            ids += store.decide(scene_id, obj, body.reject, REJECTED, body.reviewer, expected=body.expected)
    except ReviewConflict as exc:
        raise HTTPException(409, str(exc)) from None
    except ReviewError as exc:
        raise HTTPException(422, str(exc)) from None
    return {"decisions": ids, "progress": store.progress(scene_id)}


@router.get("/review/progress", responses=error_responses(401, 404))
def review_progress(state: State) -> dict[str, Any]:
    """Review progress over the whole dataset and per scene."""
    store = review_store(state)
    return {"overall": store.progress(), "scenes": [{"id": s, **store.progress(s)} for s in store.scenes()]}


@router.post("/export", responses=error_responses(400, 401, 404, 422))
def export(state: State, body: ExportRequest) -> dict[str, Any]:
    """Write the accepted grasps as a Grasp-Anything-6D folder under the export root (default ``DATASET/exports``); accepted ones that cannot be written come back as ``not_exported``."""
    store = review_store(state)
    root = state.export_root or (Path(state.source.root) / "exports")
    out = root / body.name
    try:
        report = export_reviewed(store, state.source.root, out, include_auto_ok=body.include_auto_ok)
    except LGrasp6DError as exc:
        raise HTTPException(422, str(exc)) from None
    return {"out": str(out), "scenes": report.scenes, "grasps": report.grasps, "not_exported": report.not_exported}
