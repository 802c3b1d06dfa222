"""Which scene object a typed prompt names: the same prompt, else the most similar one (MiniLM cosine)."""

from __future__ import annotations

import numpy as np

MATCH_SIMILARITY = 0.75


def match_prompt(encoder, prompt: str, prompts: list[str], threshold: float = MATCH_SIMILARITY) -> tuple[int | None, float | None]:
    """(object index, similarity) of the scene prompt ``prompt`` names; (None, None) when none is close enough."""
    if not prompts:
        return None, None
    lowered = [p.strip().lower() for p in prompts]
    if prompt.strip().lower() in lowered:
        return lowered.index(prompt.strip().lower()), 1.0
    emb = encoder.encode([prompt, *prompts]).numpy()
    emb /= np.linalg.norm(emb, axis=1, keepdims=True) + 1e-12
    sims = emb[1:] @ emb[0]
    best = int(sims.argmax())
    return (best, float(sims[best])) if sims[best] >= threshold else (None, None)
