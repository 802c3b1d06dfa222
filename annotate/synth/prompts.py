"""Dataset-style grasp prompts ("Give me the red apple"): a template around a unique noun phrase.

The noun phrase is colour + category; when two objects share both, the size word ("small" /
"large") tells them apart. A size word is sometimes added when not needed too, as people do.
Noun phrases are unique within a scene, so no prompt can name two objects.
"""

from __future__ import annotations

import numpy as np

from annotate.synth.objects import SceneObject
from model.errors import InputError

TEMPLATES = (
    "Give me the {}",
    "Grasp the {}",
    "Pick up the {}",
    "Hand me the {}",
    "Get me the {}",
    "Bring me the {}",
    "Hold the {}",
    "Take the {}",
    "Get the {}",
    "Pick the {}",
)
SPARE_SIZE_WORD = 0.15  # chance of "small"/"large" on an object that needs none


def _size_word(obj: SceneObject) -> str:
    return "small" if obj.size < 0.5 else "large"


def noun_phrases(objects: list[SceneObject], rng: np.random.Generator) -> list[str]:
    """A unique description per object: colour and category, plus size where a twin needs it."""
    volumes = [float(o.mesh.volume) for o in objects]
    phrases = []
    for i, obj in enumerate(objects):
        twins = [j for j, o in enumerate(objects) if j != i and (o.category, o.colour) == (obj.category, obj.colour)]
        size = ""
        if twins:
            size = "small" if all(volumes[i] < volumes[j] for j in twins) else "large" if all(volumes[i] > volumes[j] for j in twins) else ""
        elif rng.random() < SPARE_SIZE_WORD and not any(o.category == obj.category for j, o in enumerate(objects) if j != i):
            size = _size_word(obj)
        phrases.append(" ".join(p for p in (size, obj.colour, obj.category) if p))
    if len(set(phrases)) != len(phrases):
        raise InputError(f"objects cannot be told apart by colour and size: {phrases}")
    return phrases


def make_prompts(objects: list[SceneObject], rng: np.random.Generator) -> list[str]:
    """One prompt per object, unique within the scene; prompt i names object i."""
    return [str(rng.choice(TEMPLATES)).format(p) for p in noun_phrases(objects, rng)]
