"""What a checkpoint carries beside the grasp model: the learned grasp evaluator and the grounding matcher, each checked."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from model.errors import first_line
from model.grounding.matcher import GroundingModel
from model.io.checkpoint import CheckpointError
from model.network.evaluator import GraspEvaluator

_BAD = (ValueError, RuntimeError, KeyError, TypeError)


def carried_parts(path: Path, payload: dict[str, Any], dim: int) -> tuple[GraspEvaluator | None, GroundingModel | None]:
    """The checkpoint's evaluator and matcher (None where it has none), each reading ``dim``-D text like the model."""
    evaluator = grounding = None
    if payload.get("evaluator") is not None:
        try:
            evaluator = GraspEvaluator.from_payload(payload["evaluator"])
        except _BAD as exc:
            raise CheckpointError(f"{path}: its grasp evaluator does not load ({first_line(exc)[:200]})") from None
        if evaluator.net.config.text_dim != dim:
            raise CheckpointError(f"{path}: its grasp evaluator is {evaluator.net.config.text_dim}-D, the model {dim}-D")
    if payload.get("grounding") is not None:
        try:
            grounding = GroundingModel.from_payload(payload["grounding"])
        except _BAD as exc:
            raise CheckpointError(f"{path}: its grounding matcher does not load ({first_line(exc)[:200]})") from None
        if grounding.net.text_dim != dim:
            raise CheckpointError(f"{path}: its grounding matcher reads {grounding.net.text_dim}-D text, the model {dim}-D")
    return evaluator, grounding
