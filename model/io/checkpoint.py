"""Versioned single-file checkpoints: weights plus the config and text encoder that made them.

A checkpoint is a ``torch.save`` of plain containers and tensors only, so it loads with
``weights_only=True`` (no code runs). It carries ``format`` (this module's version), the model
config, the text-encoder name and the training step; loading checks all three and says what is
wrong in one line. An optional ``"evaluator"`` entry holds the learned grasp evaluator that ranks
the detection pipeline's candidates (``model.network.evaluator``); an optional ``"grounding"`` entry
the matcher that finds the named object among the cloud's proposals (``model.grounding``). Writes are atomic: an interrupted save leaves the previous file intact.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from model.io.atomic import write_atomic
from model.errors import LGrasp6DError, first_line

FORMAT = "lgrasp6d-checkpoint/1"


class CheckpointError(LGrasp6DError):
    """A checkpoint file that cannot be used: missing, corrupt, another format or another encoder."""


def save_checkpoint(
    path: str | os.PathLike,
    model_state: dict[str, torch.Tensor],
    config: dict[str, Any],
    text_encoder: str,
    step: int = 0,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint atomically (temp file in the same folder, fsync, rename)."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "config": dict(config),
        "text_encoder": str(text_encoder),
        "step": int(step),
        "model": {k: v.detach().cpu() for k, v in model_state.items()},
        "extra": dict(extra or {}),
    }
    write_atomic(path, lambda fh: torch.save(payload, fh))
    return path


def load_checkpoint(path: str | os.PathLike, text_encoder: str | None = None, map_location: str = "cpu") -> dict[str, Any]:
    """Read and check a checkpoint; ``text_encoder``, when given, must match the one it was trained with."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # torch.load raises many types for corrupt or unsafe files
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {first_line(exc)})") from None
    if not isinstance(payload, dict) or "format" not in payload:
        raise CheckpointError(f"{path}: not an LGrasp6D checkpoint (no format field); convert official weights with `lgrasp6d convert-checkpoint`")
    if payload["format"] != FORMAT:
        raise CheckpointError(f"{path}: checkpoint format {payload['format']!r}, this version reads {FORMAT!r}")
    for key, kind in (("config", dict), ("text_encoder", str), ("model", dict), ("step", int)):
        if not isinstance(payload.get(key), kind):
            raise CheckpointError(f"{path}: checkpoint field {key!r} is missing or malformed")
    if text_encoder is not None and payload["text_encoder"] != text_encoder:
        raise CheckpointError(
            f"{path}: trained with text encoder {payload['text_encoder']!r}, but {text_encoder!r} was asked for"
        )
    return payload


def with_evaluator(src: str | os.PathLike, dst: str | os.PathLike, evaluator: dict[str, Any]) -> Path:
    """Write ``src``'s checkpoint to ``dst`` (atomically) carrying ``evaluator`` (``GraspEvaluator.to_payload()``).

    The grasp model's fields are copied unchanged; a previous evaluator is replaced.
    """
    return with_part(src, dst, "evaluator", evaluator)


def with_grounding(src: str | os.PathLike, dst: str | os.PathLike, grounding: dict[str, Any]) -> Path:
    """Write ``src``'s checkpoint to ``dst`` carrying the grounding matcher ``grounding`` (``GroundingModel.to_payload()``)."""
    return with_part(src, dst, "grounding", grounding)


def with_part(src: str | os.PathLike, dst: str | os.PathLike, key: str, part: dict[str, Any]) -> Path:
    """``src``'s checkpoint written to ``dst`` (atomically) with ``part`` under ``key``, everything else unchanged."""
    payload = load_checkpoint(src)
    payload[key] = part
    dst = Path(dst)
    write_atomic(dst, lambda fh: torch.save(payload, fh))
    return dst
