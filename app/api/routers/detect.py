"""The detection route: grasps for a prompt on a served scene or an uploaded capture, queued for the model."""

from __future__ import annotations

import asyncio
import time

import numpy as np
from fastapi import APIRouter, HTTPException, Request
from pydantic import ValidationError

from app.api.captures import depth_capture, points_capture
from app.api.deps import State, scene_or_404
from app.api.schemas import DetectParams, DetectResponse, error_responses
from app.api.state import ServiceState
from app.prompt_match import match_prompt
from model.errors import InputError
from model.evaluation.metrics import grasp_landing
from model.grounding.ground import Grounding
from model.sampling.pipeline import Delivery
from model.sampling.plan import DetectRequest

router = APIRouter(tags=["detect"])
GRASP_KEYS = ("rank", "pose", "width", "collision", "held_points", "passed", "score", "evaluator", "repair", "reason", "support")
TIMED = ("encode", "ground", "sample", "check", "repair", "score", "total")


async def _params_and_points(state: ServiceState, request: Request) -> tuple[DetectParams, np.ndarray, np.ndarray | None]:
    """The parameters, the model-input points, and the target's mask when one is known (an upload's ``mask``
    part, or the served scene's label for the prompt: it scores; an uploaded one is grasped with ``target="mask"``)."""
    ctype = request.headers.get("content-type", "")
    try:
        if ctype.startswith("multipart/form-data"):
            form = await request.form(max_files=4, max_fields=8)
            try:
                params = DetectParams.model_validate_json(form.get("params") or "{}")
                parts = {k: await form[k].read() for k in ("points", "depth", "rgb", "mask") if hasattr(form.get(k), "read")}
                if "points" in parts:
                    return params, points_capture(parts["points"], seed=params.seed), None
                if "depth" in parts:
                    pts, mask = depth_capture(parts["depth"], form["depth"].filename or "depth.png", form.get("intrinsics"),
                                              parts.get("rgb"), parts.get("mask"), seed=params.seed)
                    return params, pts, mask
                raise InputError("a capture needs a 'points' (.npy) or a 'depth' (PNG mm / .npy m) file part")
            finally:
                await form.close()
        body = await request.body()
        params = DetectParams.model_validate_json(body or b"{}")
    except ValidationError as exc:
        raise HTTPException(422, exc.errors(include_url=False, include_context=False, include_input=False)) from None
    if params.scene_id is None:
        raise InputError("give 'scene_id' (JSON) or upload a capture (multipart: params + points or depth + intrinsics)")
    scene = scene_or_404(state, params.scene_id)
    target, _ = match_prompt(state.detector.text_encoder, params.prompt, scene.prompts)
    mask = scene.masks.get(target) if target is not None else None
    return params, scene.points, mask


_BINARY = {"type": "string", "format": "binary"}
# The body is read by hand (JSON, or multipart with files), so FastAPI cannot document it: this does.
DETECT_BODY = {"requestBody": {"required": True, "content": {
    "application/json": {"schema": DetectParams.model_json_schema()},
    "multipart/form-data": {"schema": {"type": "object", "required": ["params"], "properties": {
        "params": {"type": "string", "description": "the JSON parameters, without scene_id"},
        "points": {**_BINARY, "description": ".npy (N, 3) or (N, 6), camera frame, metres"},
        "depth": {**_BINARY, "description": "16-bit PNG in millimetres, or float .npy in metres"},
        "intrinsics": {"type": "string", "description": 'JSON {"fx", "fy", "cx", "cy"} in pixels (with depth)'},
        "rgb": {**_BINARY, "description": "colour image of the depth's size"},
        "mask": {**_BINARY, "description": "the object's mask, of the depth's size: it scores the grasps, and with target 'mask' they are for it"},
    }}},
}}}


@router.post("/detect", response_model=DetectResponse, responses=error_responses(400, 401, 404, 413, 422, 503),
             openapi_extra=DETECT_BODY)
async def detect(request: Request, state: State) -> DetectResponse:
    """Grasps for a prompt: JSON ``{"scene_id", "prompt", ...}``, or multipart ``params`` (JSON) + ``points`` / ``depth`` + ``intrinsics`` [+ ``rgb``, ``mask``]."""
    if state.detector is None:
        raise HTTPException(503, f"no model loaded: {state.detector_error}")
    params, points, mask = await _params_and_points(state, request)
    pointed = _pointed(params, points, mask)
    job_request = DetectRequest(
        prompt=params.prompt, n=params.n, sampler=params.sampler, steps=None if params.sampler == "ddpm" else params.steps,
        w=params.w, npg=params.npg, form_name=params.guidance, w_neg=params.w_neg, negatives=tuple(params.negatives),
        seed=params.seed, raw=params.raw, oversample=params.oversample, repair=params.repair, ground=params.ground,
    )
    plan = state.pipeline.plan(job_request)

    def job() -> tuple[float, Delivery]:
        started = time.perf_counter()
        return started, state.pipeline.run(points, plan, target=pointed)

    fut, queued = state.queue.submit(job)
    started, out = await asyncio.wrap_future(fut)
    on_target = None
    if mask is not None:  # scoring only: the order above never saw the mask
        on_target, _ = grasp_landing(points[:, :3], {0: mask}, 0, out.poses, out.widths)
    T = state.T_base_camera
    grasps = [
        {
            **{k: g[k] for k in GRASP_KEYS},
            "pose_base": (T @ out.poses[i]).tolist() if T is not None else None,
            "target": None if on_target is None else bool(on_target[i]),
        }
        for i, g in enumerate(out.grasps())
    ]
    timings = {"queue_ms": (started - queued) * 1e3, **{f"{k}_ms": out.timings[k] * 1e3 for k in TIMED}}
    return DetectResponse(grasps=grasps, timings=timings, scene_id=params.scene_id, points=int(points.shape[0]),
                          raw=job_request.raw, candidates=int(len(out.raw.widths)), passed=out.passed,
                          evaluator=out.evaluator, npg=out.npg,
                          guidance=None if out.form is None else out.form.describe(),
                          grounding=None if out.grounding is None else out.grounding.to_json())


def _pointed(params: DetectParams, points: np.ndarray, mask: np.ndarray | None) -> Grounding | None:
    """The object the caller pointed at: the uploaded mask with ``target="mask"``, or ``target_points`` of a served scene."""
    if params.target == "mask":
        if mask is None or params.scene_id is not None:
            raise InputError("target 'mask' grasps an uploaded capture's 'mask' part: upload one (multipart), or send target_points")
        return Grounding.pointed(np.asarray(mask, bool), "mask")
    if params.target_points is not None:
        index = np.asarray(params.target_points, np.int64)
        if index.size == 0 or index.min() < 0 or index.max() >= len(points):
            raise InputError(f"target_points must be indices of the cloud's {len(points)} points")
        chosen = np.zeros(len(points), bool)
        chosen[index] = True
        return Grounding.pointed(chosen, "target_points")
    return None
