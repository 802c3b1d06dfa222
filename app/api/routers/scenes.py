"""Scene routes: list the served dataset's scenes, describe one, and send its points."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
from fastapi import APIRouter, Query, Response

from app.api.deps import State, scene_or_404
from app.api.schemas import error_responses

router = APIRouter(tags=["scenes"])


@router.get("/scenes", responses=error_responses(401, 422))
def scenes(state: State, offset: int = Query(0, ge=0), limit: int = Query(100, ge=1, le=1000), q: str = "") -> dict[str, Any]:
    """A page of scene ids, those containing ``q`` (any case), with the total that match."""
    ids = [s for s in state.source.scene_ids() if q.lower() in s.lower()]
    page = ids[offset : offset + limit]
    return {"scenes": [{"id": s} for s in page], "total": len(ids), "offset": offset, "limit": limit}


@router.get("/scenes/{scene_id}", responses=error_responses(401, 404, 422))
def scene(state: State, scene_id: str) -> dict[str, Any]:
    """One scene: its point count, prompts, which objects have masks, and grasps per object."""
    s = scene_or_404(state, scene_id)
    return {
        "id": s.id,
        "points": int(s.points.shape[0]),
        "prompts": s.prompts,
        "masks": sorted(s.masks),
        "grasps": {str(i): int(len(g.widths)) for i, g in s.grasps.items()},
    }


@router.get("/scenes/{scene_id}/points", response_model=None, responses=error_responses(401, 404, 422))
def scene_points(state: State, scene_id: str, format: str = Query("npy", pattern="^(npy|json)$")) -> Response | dict[str, Any]:
    """The model-input points ``(N, 6)``, xyz + rgb: a ``.npy`` download (no pickles), or JSON lists."""
    s = scene_or_404(state, scene_id)
    if format == "json":
        return {"points": s.points.tolist()}
    buf = io.BytesIO()
    np.save(buf, s.points, allow_pickle=False)
    return Response(buf.getvalue(), media_type="application/octet-stream",
                    headers={"Content-Disposition": f'attachment; filename="{scene_id}.npy"'})
