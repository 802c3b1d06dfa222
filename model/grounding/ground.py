"""Ground a prompt in a cloud: the object it names (a mask over the points), how sure, and the runners-up.

``Grounder.ground`` is what every front end calls through the detection pipeline: proposals of the
cloud (computed once per cloud and cached, they do not depend on the prompt), their features, and the
matcher's choice for the prompt's embedding. ``found`` is false when the matcher prefers *none* or its
best proposal's probability is under :data:`model.defaults.GROUNDING_CONFIDENCE`.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from model.defaults import GROUNDING_ALTERNATIVES, GROUNDING_CONFIDENCE
from model.errors import InputError
from model.geometry.cloud_prep import cloud_digest
from model.grounding.colour_words import colour_pair_features
from model.grounding.features import proposal_features, srgb_to_lab
from model.grounding.matcher import GroundingModel, Match
from model.grounding.proposals import Proposals, propose

CACHE_CLOUDS = 8  # clouds whose proposals are kept (a viewer session asks many prompts of one cloud)


@dataclass(frozen=True)
class Grounding:
    """One prompt's grounding in one cloud."""

    found: bool
    confidence: float  # the best proposal's probability (0..1); *none* wins when it is highest
    mask: np.ndarray | None  # (N,) bool: the chosen proposal (also when not found: the best guess)
    alternatives: tuple[tuple[float, int], ...]  # (confidence, points) of the next proposals, best first
    source: str = "prompt"  # "prompt": the matcher chose it; otherwise what the user pointed with ("clicked object", "mask")

    @classmethod
    def pointed(cls, mask: np.ndarray, source: str = "mask") -> Grounding:
        """The object the user pointed at (a click, a box, an uploaded mask): found, with certainty."""
        mask = np.asarray(mask, bool).reshape(-1)
        if not mask.any():
            raise InputError("the target mask selects no point of the cloud")
        return cls(True, 1.0, mask.copy(), (), source)

    @property
    def object_points(self) -> int:
        return 0 if self.mask is None else int(self.mask.sum())

    def to_json(self) -> dict[str, Any]:
        """What the API, ``sample --json`` and ``eval`` report."""
        return {"found": self.found, "confidence": round(self.confidence, 4), "object_points": self.object_points,
                "alternatives": [{"confidence": round(c, 4), "object_points": n} for c, n in self.alternatives],
                "source": self.source}

    def readout(self, prompt: str) -> str:
        """One line for the viewer: what was found, or that nothing matches."""
        if self.source != "prompt":
            return f"target: {self.source} ({self.object_points} points)"
        if self.found:
            return f"target: {self.object_points} points match {prompt!r} (confidence {self.confidence:.2f})"
        return f"no object here matches {prompt!r} (best {self.confidence:.2f})"


class Grounder:
    """A trained matcher and a cache of clouds' proposals."""

    def __init__(self, model: GroundingModel, threshold: float = GROUNDING_CONFIDENCE) -> None:
        self.model, self.threshold = model, float(threshold)
        self._cache: OrderedDict[str, tuple[Proposals, np.ndarray, np.ndarray]] = OrderedDict()
        self._lock = threading.Lock()  # the viewer's compute thread and the API's queue share one pipeline

    def proposals(self, points: np.ndarray, digest: str | None = None) -> tuple[Proposals, np.ndarray, np.ndarray]:
        """The cloud's proposals, their features and the points' CIELAB colours (cached by the cloud's
        :func:`~model.geometry.cloud_prep.cloud_digest`; ``digest``: it, when the caller has it)."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        key = digest or cloud_digest(pts)
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return self._cache[key]
        found = propose(pts)
        entry = (found, proposal_features(pts, found.masks, found.plane), srgb_to_lab(pts[:, 3:6]))
        with self._lock:
            self._cache[key] = entry
            if len(self._cache) > CACHE_CLOUDS:
                self._cache.popitem(last=False)
        return entry

    def scores(self, points: np.ndarray, prompt: str, text: np.ndarray, digest: str | None = None
               ) -> tuple[Proposals, Match]:
        """The cloud's proposals and the matcher's verdict on each for ``prompt`` (embedded as ``text`` ``(D,)``)."""
        found, feats, lab = self.proposals(points, digest)
        if not found.count:
            return found, Match(None, 0.0, np.zeros(0))
        return found, self.model.match(text, feats, colour_pair_features(prompt, lab, found.masks))

    def ground(self, points: np.ndarray, prompt: str, text: np.ndarray, digest: str | None = None) -> Grounding:
        """The object of ``points`` ``(N, 6)`` that ``prompt`` (embedded as ``text`` ``(D,)``) names."""
        found, match = self.scores(points, prompt, text, digest)
        if not found.count:
            return Grounding(False, 0.0, None, ())
        order = np.argsort(-match.probs, kind="stable")
        best = int(order[0])
        sizes = found.masks.sum(1)
        alternatives = tuple((float(match.probs[k]), int(sizes[k])) for k in order[1:1 + GROUNDING_ALTERNATIVES])
        chosen = match.choice is not None and match.confidence >= self.threshold
        return Grounding(chosen, float(match.probs[best]), found.masks[best].copy(), alternatives)
