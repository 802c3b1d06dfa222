"""How well grounding names the prompt's object, and how often it says nothing matches.

A *present* prompt is one of a scene's labelled objects: its grounding is **correct** when it is
found and the chosen object overlaps the label with an IoU of at least :data:`MATCH_IOU`, and
**flagged** when it is not found (a false abstention). An *absent* prompt is drawn from other scenes
and names nothing in this one (:class:`model.grounding.absent.AbsentPrompts`): it should be flagged.
Labels only score: the grounding never sees them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from model.grounding.absent import AbsentPrompts
from model.grounding.ground import Grounding
from model.grounding.proposals import overlaps

MATCH_IOU = 0.5  # the chosen object is the named one when it overlaps the label at least this much


def grounding_iou(grounding: Grounding | None, label: np.ndarray | None) -> float | None:
    """IoU of the chosen object with the label (None without a choice or a label)."""
    if grounding is None or grounding.mask is None or label is None:
        return None
    return float(overlaps(grounding.mask[None], np.asarray(label, bool))[0])


def present_record(grounding: Grounding, label: np.ndarray | None) -> dict[str, Any]:
    """A labelled prompt's grounding, scored: its JSON, the IoU of its choice and whether it is correct."""
    iou = grounding_iou(grounding, label)
    return {**grounding.to_json(), "iou": None if iou is None else round(iou, 4),
            "correct": bool(grounding.found and iou is not None and iou >= MATCH_IOU)}


def absent_draws(pool: Sequence[str], scenes: Sequence[tuple[str, Sequence[str]]], k: int, seed: int) -> dict[str, list[str]]:
    """Up to ``k`` prompts per scene (id, its prompts) from ``pool`` that name none of its objects; the same seed, the same draws."""
    absent = AbsentPrompts(list(pool))
    rng = np.random.default_rng(seed)
    return {sid: absent.draw(list(prompts), k, rng) for sid, prompts in scenes}


def abstention_summary(present: Sequence[dict[str, Any]], absent: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Rates over grounding records: present prompts correct and flagged, absent prompts flagged (None where there are none)."""

    def rate(rows: Sequence[dict[str, Any]], key: str, value: bool = True) -> float | None:
        return float(np.mean([r[key] == value for r in rows])) if rows else None

    return {"present": len(present), "present_correct": rate(present, "correct"),
            "present_flagged": rate(present, "found", False),
            "absent": len(absent), "absent_flagged": rate(absent, "found", False)}


def score_grounding(
    ground: Callable[[np.ndarray, str], Grounding],
    dataset: Any,
    scene_ids: Sequence[str],
    *,
    absent_per_scene: int = 3,
    seed: int = 1,
    pool: Sequence[str] | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Present and absent records of ``ground(points, prompt)`` on ``dataset``'s ``scene_ids`` (anything with
    load_points / load_prompts / load_mask); absent prompts from ``pool`` (default: the scenes' own prompts)."""
    prompts = {sid: list(dataset.load_prompts(sid) or []) for sid in scene_ids}
    draws = absent_draws([p for ps in prompts.values() for p in ps] if pool is None else pool,
                         list(prompts.items()), absent_per_scene, seed)
    present, absent = [], []
    for sid in scene_ids:
        points = dataset.load_points(sid)
        for i, prompt in enumerate(prompts[sid]):
            label = dataset.load_mask(sid, i, len(points))
            if label is not None:
                present.append({"scene": sid, "object": i, "prompt": prompt, **present_record(ground(points, prompt), label)})
        for prompt in draws[sid]:
            absent.append({"scene": sid, "prompt": prompt, **ground(points, prompt).to_json()})
        if progress is not None:
            progress(1)
    return present, absent
