"""The FastAPI application: scenes, detection, reachability, review, export, and the dashboard.

All model work goes through one bounded :class:`~app.api.job_queue.JobQueue`; a full queue is a
503 with ``Retry-After``. Uploads are capped (``max_upload`` bytes, counted as they arrive), and
when a token is configured every API call needs ``Authorization: Bearer <token>`` (compared in
constant time). The dashboard (``static/``) is served at ``/``.
"""

from __future__ import annotations

import asyncio
import hmac
import io
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from fastapi import FastAPI, HTTPException, Query, Request
from fastapi.responses import JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import ValidationError

from annotate.export import export_reviewed
from annotate.review_store import ACCEPTED, REJECTED, ReviewConflict, ReviewError, ReviewStore
from app.api.captures import depth_capture, points_capture
from app.api.job_queue import JobQueue, QueueFull
from app.api.schemas import DetectParams, DetectResponse, ExportRequest, ReachRequest, ReviewDecision
from app.ik.base_pose import check_transform
from app.ik.reachability import reachability
from app.ik.robot import Robot
from app.prompt_match import match_prompt
from app.scene_sources import SceneSource
from model.detector import Detector
from model.errors import InputError, LGrasp6DError
from model.metrics import grasp_landing
from model.pipeline import DetectRequest, Pipeline

STATIC = Path(__file__).resolve().parents[2] / "static"
OPEN_PATHS = ("/", "/docs", "/openapi.json", "/docs/oauth2-redirect")
DEFAULT_MAX_UPLOAD = 50 * 1024 * 1024


@dataclass
class ServiceState:
    """What the service serves; built once by ``lgrasp6d serve`` or the viewer."""

    source: SceneSource
    detector: Detector | None
    detector_error: str | None = None
    store: ReviewStore | None = None
    robot: Robot | None = None
    T_base_camera: np.ndarray | None = None
    export_root: Path | None = None
    token: str | None = None
    max_upload: int = DEFAULT_MAX_UPLOAD
    queue_size: int = 8
    viewer_url: str | None = None
    queue: JobQueue = field(init=False)
    pipeline: Pipeline | None = field(init=False)  # the one detection pipeline, with its scene-encoding cache
    scene_set: frozenset[str] = field(init=False)  # sources list their scenes once, when opened

    def __post_init__(self) -> None:
        self.queue = JobQueue(self.queue_size)
        self.pipeline = Pipeline(self.detector) if self.detector is not None else None
        self.scene_set = frozenset(self.source.scene_ids())


class _UploadTooLarge(Exception):
    pass


class BodyLimit:
    """ASGI middleware: count request-body bytes as they arrive; more than ``limit`` is a 413."""

    def __init__(self, app, limit: int) -> None:
        self.app, self.limit = app, limit

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        limit = self.limit
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            return await _send_json(send, 413, {"detail": f"upload of {int(declared)} bytes is more than the {limit} allowed"})
        seen = 0

        async def counted():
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


async def _send_json(send, status: int, body: dict) -> None:
    import json

    data = json.dumps(body).encode()
    await send({"type": "http.response.start", "status": status, "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(data)).encode())]})
    await send({"type": "http.response.body", "body": data})


def create_app(state: ServiceState) -> FastAPI:
    app = FastAPI(
        title="LGrasp6D Studio API",
        description="Language-driven 6-DoF grasp detection. Poses are 4x4 in the camera frame (x right, y down, z forward), metres.",
        version="1",
    )
    app.state.service = state

    @app.middleware("http")
    async def _auth(request: Request, call_next):
        if state.token and request.url.path not in OPEN_PATHS and not request.url.path.startswith("/static/"):
            given = request.headers.get("authorization", "")
            expected = f"Bearer {state.token}"
            if not hmac.compare_digest(given.encode(), expected.encode()):
                return JSONResponse({"detail": "missing or wrong bearer token"}, status_code=401, headers={"WWW-Authenticate": "Bearer"})
        return await call_next(request)

    @app.exception_handler(InputError)
    async def _input_error(_: Request, exc: InputError):
        return JSONResponse({"detail": str(exc)}, status_code=422)

    @app.exception_handler(QueueFull)
    async def _busy(_: Request, exc: QueueFull):
        return JSONResponse({"detail": str(exc)}, status_code=503, headers={"Retry-After": str(exc.retry_after)})

    # ------------------------------------------------------------------------------ status
    @app.get("/healthz")
    def healthz() -> dict[str, Any]:
        det = state.detector
        return {
            "ok": True,
            "model_loaded": det is not None,
            "model_error": state.detector_error,
            "text_encoder": det.text_encoder.name if det is not None and hasattr(det.text_encoder, "name") else None,
            "device": str(det.device) if det is not None else None,
            "queue": {"pending": state.queue.pending(), "size": state.queue.size},
        }

    @app.get("/summary")
    def summary() -> dict[str, Any]:
        """The dashboard's header: dataset, model, review progress, viewer link."""
        return {
            "dataset": str(state.source.root),
            "kind": state.source.kind,
            "scenes": len(state.scene_set),
            "model_loaded": state.detector is not None,
            "review": state.store.progress() if state.store is not None else None,
            "viewer_url": state.viewer_url,
        }

    # ------------------------------------------------------------------------------ scenes
    def _scene(scene_id: str):
        if scene_id not in state.scene_set:
            raise HTTPException(404, f"no scene {scene_id!r}")
        try:
            return state.source.load(scene_id)
        except LGrasp6DError as exc:
            raise HTTPException(422, f"scene {scene_id} cannot be read: {exc}") from None

    @app.get("/scenes")
    def scenes(offset: int = Query(0, ge=0), limit: int = Query(100, ge=1, le=1000), q: str = "") -> dict[str, Any]:
        ids = [s for s in state.source.scene_ids() if q.lower() in s.lower()]
        page = ids[offset : offset + limit]
        return {"scenes": [{"id": s} for s in page], "total": len(ids), "offset": offset, "limit": limit}

    @app.get("/scenes/{scene_id}")
    def scene(scene_id: str) -> dict[str, Any]:
        s = _scene(scene_id)
        return {
            "id": s.id,
            "points": int(s.points.shape[0]),
            "prompts": s.prompts,
            "masks": sorted(s.masks),
            "grasps": {str(i): int(len(g.widths)) for i, g in s.grasps.items()},
        }

    @app.get("/scenes/{scene_id}/points")
    def scene_points(scene_id: str, format: str = Query("npy", pattern="^(npy|json)$")):
        s = _scene(scene_id)
        if format == "json":
            return {"points": s.points.tolist()}
        buf = io.BytesIO()
        np.save(buf, s.points, allow_pickle=False)
        return Response(buf.getvalue(), media_type="application/octet-stream",
                        headers={"Content-Disposition": f'attachment; filename="{scene_id}.npy"'})

    # ------------------------------------------------------------------------------ detect
    async def _params_and_points(request: Request) -> tuple[DetectParams, np.ndarray, np.ndarray | None, Any]:
        ctype = request.headers.get("content-type", "")
        try:
            if ctype.startswith("multipart/form-data"):
                form = await request.form(max_files=4, max_fields=8)
                try:
                    params = DetectParams.model_validate_json(form.get("params") or "{}")
                    parts = {k: await form[k].read() for k in ("points", "depth", "rgb", "mask") if hasattr(form.get(k), "read")}
                    if "points" in parts:
                        return params, points_capture(parts["points"], seed=params.seed), None, None
                    if "depth" in parts:
                        pts, mask = depth_capture(parts["depth"], form["depth"].filename or "depth.png", form.get("intrinsics"),
                                                  parts.get("rgb"), parts.get("mask"), seed=params.seed)
                        return params, pts, mask, None
                    raise InputError("a capture needs a 'points' (.npy) or a 'depth' (PNG mm / .npy m) file part")
                finally:
                    await form.close()
            body = await request.body()
            params = DetectParams.model_validate_json(body or b"{}")
        except ValidationError as exc:
            raise HTTPException(422, exc.errors(include_url=False, include_context=False, include_input=False)) from None
        if params.scene_id is None:
            raise InputError("give 'scene_id' (JSON) or upload a capture (multipart: params + points or depth + intrinsics)")
        scene = _scene(params.scene_id)
        target, _ = match_prompt(state.detector.text_encoder, params.prompt, scene.prompts)
        mask = scene.masks.get(target) if target is not None else None
        return params, scene.points, mask, scene

    @app.post("/detect", response_model=DetectResponse)
    async def detect(request: Request) -> DetectResponse:
        """Grasps for a prompt: JSON ``{"scene_id", "prompt", ...}``, or multipart ``params`` (JSON) + ``points`` / ``depth`` + ``intrinsics`` [+ ``rgb``, ``mask``]."""
        if state.detector is None:
            raise HTTPException(503, f"no model loaded: {state.detector_error}")
        params, points, mask, scene = await _params_and_points(request)
        request = DetectRequest(
            prompt=params.prompt, n=params.n, sampler=params.sampler, steps=None if params.sampler == "ddpm" else params.steps,
            w=params.w, npg=params.npg, negatives=tuple(params.negatives), seed=params.seed, raw=params.raw,
            oversample=params.oversample, repair=params.repair,
        )
        state.pipeline.validate(request)

        def job():
            started = time.perf_counter()
            return started, state.pipeline.run(points, request)

        fut, queued = state.queue.submit(job)
        started, out = await asyncio.wrap_future(fut)
        on_target = None
        if mask is not None:  # scoring only: the order above never saw the mask
            on_target, _ = grasp_landing(points[:, :3], {0: mask}, 0, out.poses, out.widths)
        T = state.T_base_camera
        grasps = [
            {
                **{k: g[k] for k in ("rank", "pose", "width", "collision", "held_points", "passed", "score", "evaluator",
                                     "repair", "reason", "support")},
                "pose_base": (T @ out.poses[i]).tolist() if T is not None else None,
                "target": None if on_target is None else bool(on_target[i]),
            }
            for i, g in enumerate(out.grasps())
        ]
        t = out.timings
        timings = {"queue_ms": (started - queued) * 1e3, **{f"{k}_ms": t[k] * 1e3 for k in ("encode", "sample", "check", "repair", "score", "total")}}
        return DetectResponse(grasps=grasps, timings=timings, scene_id=params.scene_id, points=int(points.shape[0]),
                              raw=request.raw, candidates=int(len(out.raw.widths)), passed=out.passed,
                              evaluator=out.evaluator, npg=out.npg)

    # ------------------------------------------------------------------------------- reach
    @app.post("/reach")
    async def reach(body: ReachRequest) -> dict[str, Any]:
        if state.robot is None:
            raise HTTPException(503, "no robot model configured")
        T = check_transform(body.T_base_camera) if body.T_base_camera is not None else state.T_base_camera
        if T is None:
            raise InputError("no base pose: send T_base_camera or start the service with --base-pose")
        poses = np.asarray(body.poses, float)
        fut, _ = state.queue.submit(lambda: reachability(state.robot, T, poses))
        answers = await asyncio.wrap_future(fut)
        return {"grasps": [a.to_dict() for a in answers]}

    # ------------------------------------------------------------------------------ review
    def _store() -> ReviewStore:
        if state.store is None:
            raise HTTPException(404, "this dataset has no review store (lift it with `lgrasp6d lift`)")
        return state.store

    @app.get("/scenes/{scene_id}/objects/{obj}/review")
    def review_get(scene_id: str, obj: int) -> dict[str, Any]:
        rows = _store().grasps(scene_id, obj)
        if not rows:
            raise HTTPException(404, f"no lifted grasps for {scene_id} object {obj}")
        return {"grasps": [{"index": g.idx, "status": g.status, "reason": g.reason, "reviewer": g.reviewer, "at": g.at,
                            "decision_id": g.decision_id, "width": g.width, "pose": g.pose.tolist()} for g in rows]}

    @app.post("/scenes/{scene_id}/objects/{obj}/review")
    def review_post(scene_id: str, obj: int, body: ReviewDecision) -> dict[str, Any]:
        store = _store()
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

    @app.get("/review/progress")
    def review_progress() -> dict[str, Any]:
        store = _store()
        return {"overall": store.progress(), "scenes": [{"id": s, **store.progress(s)} for s in store.scenes()]}

    @app.post("/export")
    def export(body: ExportRequest) -> dict[str, Any]:
        store = _store()
        root = state.export_root or (Path(state.source.root) / "exports")
        out = root / body.name
        try:
            report = export_reviewed(store, state.source.root, out, include_auto_ok=body.include_auto_ok)
        except LGrasp6DError as exc:
            raise HTTPException(422, str(exc)) from None
        return {"out": str(out), "scenes": report.scenes, "grasps": report.grasps, "not_exported": report.not_exported}

    if STATIC.is_dir():
        app.mount("/static", StaticFiles(directory=STATIC), name="static")

        @app.get("/", include_in_schema=False)
        def index():
            return Response((STATIC / "index.html").read_bytes(), media_type="text/html")

    app.add_middleware(BodyLimit, limit=state.max_upload)
    return app
