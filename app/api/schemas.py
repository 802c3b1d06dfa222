"""Request and response bodies of the REST service, with the bounds a shared service needs."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator

from model.defaults import (DEFAULT_N, DEFAULT_OVERSAMPLE, DEFAULT_SAMPLER, DEFAULT_STEPS, MAX_GRASPS, MAX_NEGATIVES,
                            MAX_OVERSAMPLE, MAX_PROMPT, MAX_SEED, MAX_STEPS, MAX_W)
from model.sampling.guidance import FORMS

Matrix4 = list[list[float]]
MAX_TARGET_POINTS = 1_000_000


class DetectParams(BaseModel):
    """What to detect. Send ``scene_id`` (a dataset scene) as JSON, or a capture as multipart with these as ``params``."""

    model_config = ConfigDict(extra="forbid", strict=True)  # strict: 0 is not false, "5" is not 5, as the schema says

    scene_id: str | None = Field(None, description="a scene of the served dataset; omit when uploading a capture")
    prompt: str = Field(..., min_length=1, max_length=MAX_PROMPT, description="what to grasp, e.g. 'grasp the blue mug'")
    n: int = Field(DEFAULT_N, ge=1, le=MAX_GRASPS, description="number of grasps returned")
    sampler: Literal["ddim", "ddpm"] = DEFAULT_SAMPLER
    steps: int = Field(DEFAULT_STEPS, ge=1, le=MAX_STEPS, description="DDIM steps (DDPM always runs all of the checkpoint's T steps)")
    w: float | None = Field(None, ge=0.0, le=MAX_W, description="the guidance form's scale (default: the checkpoint's for its form, else the form's own)")
    npg: bool | None = Field(None, description="negative prompt guidance on/off (default: the checkpoint's choice)")
    guidance: Literal[FORMS] | None = Field(None, description="guidance form: paper, cfg, composable, perp or where (default: the checkpoint's)")
    w_neg: float | None = Field(None, ge=0.0, le=MAX_W, description="negative strength of the composable and perp forms (default: the form's)")
    negatives: list[str] = Field(default_factory=list, max_length=MAX_NEGATIVES, description="prompts not to grasp")
    seed: int = Field(0, ge=0, le=MAX_SEED)
    raw: bool = Field(False, description="return the diffusion samples as drawn: no filtering, repair or ranking")
    oversample: int = Field(DEFAULT_OVERSAMPLE, ge=1, le=MAX_OVERSAMPLE, description="candidates sampled per returned grasp (K)")
    repair: bool = Field(True, description="try to free colliding grasps (back off, open wider, small turns)")
    ground: bool = Field(True, description="ground the prompt: grasp the object the checkpoint's matcher finds it names, "
                         "and say in 'grounding' when none matches")
    target: Literal["prompt", "mask"] = Field("prompt", description="'mask': grasp the uploaded mask's object (a click or a box "
                                              "in your own UI), whatever the prompt; 'prompt': the mask only scores")
    target_points: list[int] | None = Field(None, max_length=MAX_TARGET_POINTS,
                                            description="indices of the served scene's points on the object to grasp "
                                            "(pointed at, e.g. from a click); overrides the grounding")

    @field_validator("prompt")
    @classmethod
    def _not_blank(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("prompt is blank")
        return v.strip()

    @field_validator("negatives")
    @classmethod
    def _negatives(cls, v: list[str]) -> list[str]:
        out = [p.strip() for p in v]
        if any(not p or len(p) > MAX_PROMPT for p in out):
            raise ValueError(f"negative prompts must be 1..{MAX_PROMPT} characters")
        return out


class AlternativeOut(BaseModel):
    """A runner-up object the prompt could name."""

    confidence: float
    object_points: int


class GroundingOut(BaseModel):
    """Which object the grasps are for: the grounded prompt's, or the one pointed at, and how sure."""

    found: bool = Field(..., description="an object here matches the prompt (always true for a pointed target); "
                        "when false the grasps are the model's own, unrestricted, and should not be trusted")
    confidence: float = Field(..., description="0..1: the matcher's probability for the chosen object (1 for a pointed target)")
    object_points: int = Field(..., description="cloud points of the chosen (or best-guess) object")
    alternatives: list[AlternativeOut] = Field(default_factory=list, description="the next candidates, best first")
    source: str = Field("prompt", description="'prompt' (the matcher chose) or how the target was given ('mask', 'target_points')")


class GraspOut(BaseModel):
    """One detected grasp, best first, with the checks' verdicts and the score that ranked it."""

    rank: int = Field(..., description="1 = best: passes the checks, highest score (no ground truth is used to rank)")
    pose: Matrix4 = Field(..., description="4x4 grasp pose in the camera frame (x right, y down, z forward; metres)")
    pose_base: Matrix4 | None = Field(None, description="the pose in the robot base frame, when a base pose is configured")
    width: float = Field(..., description="opening width, metres")
    collision: bool = Field(..., description="the gripper marker contains a scene point")
    held_points: int = Field(..., description="scene points between the fingers (the closing volume)")
    passed: bool = Field(..., description="collision-free and holds points between the fingers")
    score: float = Field(..., description="the ranking score: the learned evaluator's P(success), or the relative support")
    evaluator: float | None = Field(None, description="the learned grasp evaluator's P(success), when the checkpoint carries one")
    repair: str | None = Field(None, description="the move that freed this grasp from a collision, if any")
    reason: str = Field(..., description="'ok', 'ok (repaired: ...)', or what failed")
    target: bool | None = Field(None, description="scoring only: the closing volume holds the mask's points (when the dataset has a mask)")
    support: int = Field(..., description="candidates within 0.4 of this one in the 7-D grasp space (twin-aware)")


class Timings(BaseModel):
    """Where a detection's time went, in milliseconds: waiting for the model, then each stage."""

    queue_ms: float
    encode_ms: float
    ground_ms: float = Field(0.0, description="finding the prompt's object among the cloud's proposals")
    sample_ms: float
    check_ms: float
    repair_ms: float
    score_ms: float
    total_ms: float


class DetectResponse(BaseModel):
    """The answer to ``POST /detect``: the ranked grasps, how they were made, and the time taken."""

    grasps: list[GraspOut]
    timings: Timings
    raw: bool = Field(False, description="these are the raw samples (the request asked for raw)")
    candidates: int = Field(..., description="raw samples drawn (K x n, or n when raw)")
    passed: int = Field(..., description="returned grasps that pass the checks")
    evaluator: str | None = Field(None, description="the learned evaluator that ranked, or null (support)")
    npg: bool = Field(..., description="negative prompt guidance was used")
    guidance: str | None = Field(None, description="the guidance form and scales used, e.g. 'paper w=0.2' (null without guidance)")
    grounding: GroundingOut | None = Field(None, description="the object grasped; null when grounding is off or the checkpoint "
                                           "carries no matcher")
    scene_id: str | None = None
    points: int = Field(..., description="points the model saw (8192)")


class ReachRequest(BaseModel):
    """Grasp poses to check against the arm, and optionally where the camera sits in its base frame."""

    model_config = ConfigDict(extra="forbid", strict=True)  # strict: 0 is not false, "5" is not 5, as the schema says
    poses: list[Matrix4] = Field(..., min_length=1, max_length=MAX_GRASPS, description="grasp poses in the camera frame")
    T_base_camera: Matrix4 | None = Field(None, description="camera pose in the robot base frame (default: the served one)")


class ReviewDecision(BaseModel):
    """A reviewer's accept and reject lists for one object's grasps (by index), with what they last saw."""

    model_config = ConfigDict(extra="forbid", strict=True)  # strict: 0 is not false, "5" is not 5, as the schema says
    reviewer: str = Field(..., min_length=1, max_length=100)
    accept: list[int] = Field(default_factory=list, max_length=100000)
    reject: list[int] = Field(default_factory=list, max_length=100000)
    expected: dict[Annotated[int, Strict(False)], int | None] | None = Field(  # JSON keys are strings: "0" is index 0
        None, description="index -> decision id you last saw; a change since is a 409")


class ExportRequest(BaseModel):
    """Where to export the reviewed dataset, and whether untouched ``auto_ok`` grasps go too."""

    model_config = ConfigDict(extra="forbid", strict=True)  # strict: 0 is not false, "5" is not 5, as the schema says
    name: str = Field("reviewed", pattern=r"^[A-Za-z0-9_.-]{1,64}$", description="folder name under the export root")
    include_auto_ok: bool = False


class ErrorOut(BaseModel):
    """The body of every error answer: what went wrong, in words (a 422 from body validation lists the fields)."""

    detail: str | list[dict[str, Any]]


ERROR_CAUSES = {
    400: "the body is not parseable (JSON or multipart)",
    401: "missing or wrong bearer token (the service was started off loopback with --token-file)",
    404: "no such scene, object or lifted grasps, or the dataset has no review store",
    409: "someone decided one of these grasps since `expected` was read",
    413: "the request body is larger than the upload limit",
    422: "the request (or a file it names) is invalid; `detail` says what and where",
    503: "no model loaded, or the model queue is full (retry after `Retry-After` seconds)",
}


def error_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for the error codes a route can answer, each with its cause and the ErrorOut body."""
    return {code: {"model": ErrorOut, "description": ERROR_CAUSES[code]} for code in codes}
