"""What the routers share: the service's state as a FastAPI dependency, and look-ups that answer 4xx.

Routers get the :class:`~app.api.state.ServiceState` by declaring a parameter of type
:data:`State`; :func:`~app.api.service.create_app` puts it on ``app.state.service``, so no router
holds it in a closure or a global.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request

from annotate.review.review_store import ReviewStore
from app.api.state import ServiceState
from app.clouds.scene_sources import ViewScene
from model.errors import LGrasp6DError


async def service_state(request: Request) -> ServiceState:
    """The state this app serves (``async``: a plain attribute read needs no worker thread)."""
    return request.app.state.service


State = Annotated[ServiceState, Depends(service_state)]


def scene_or_404(state: ServiceState, scene_id: str) -> ViewScene:
    """The scene ``scene_id``: a 404 when the source has no such scene, a 422 when its files cannot be read."""
    if scene_id not in state.scene_set:
        raise HTTPException(404, f"no scene {scene_id!r}")
    try:
        return state.source.load(scene_id)
    except LGrasp6DError as exc:
        raise HTTPException(422, f"scene {scene_id} cannot be read: {exc}") from None


def review_store(state: ServiceState) -> ReviewStore:
    """The review store, or a 404 saying how to make one (only lifted datasets have one).

    Called inside the endpoints rather than as a dependency, so a bad body or path is still a 422
    first, as it always was.
    """
    if state.store is None:
        raise HTTPException(404, "this dataset has no review store (lift it with `lgrasp6d lift`)")
    return state.store
