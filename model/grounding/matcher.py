"""The matcher: which proposal a prompt names, or none of them, from the prompt's sentence embedding and the proposals' features.

A small network scores each proposal of a scene against the prompt (the MiniLM embedding the
diffusion model also reads) and a learned *none* logit competes with them, so a prompt that names
nothing in the cloud loses to *none*. A softmax over the proposals and *none* gives each its
probability: the chosen proposal's is the grounding's confidence. It is trained on synthetic
scenes (:mod:`model.training.matcher_train`) whose prompts name a labelled object or, drawn from
other scenes, one that is not there.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from model.io.checkpoint import CheckpointError
from model.grounding.colour_words import PAIR_FEATURES
from model.grounding.features import FEATURES, N_FEATURES

N_PAIR = len(PAIR_FEATURES)

FORMAT = "lgrasp6d-matcher/2"  # a list of member states (an ensemble)
FORMAT_ONE = "lgrasp6d-matcher/1"  # one member's "state": still read
HIDDEN = 128


class Matcher(nn.Module):
    """``forward(text (B, D), feats (B, K, F), valid (B, K), pair (B, K, P))`` -> logits ``(B, K + 1)``, the last *none*.

    ``pair``: what is known of each prompt-proposal pair without learning (the colour word's fit,
    :func:`model.grounding.colour_words.colour_pair_features`)."""

    def __init__(self, text_dim: int = 384, n_features: int = N_FEATURES, hidden: int = HIDDEN) -> None:
        super().__init__()
        self.text_dim, self.n_features, self.hidden = text_dim, n_features, hidden
        self.text = nn.Sequential(nn.Linear(text_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
        self.feat = nn.Sequential(nn.Linear(n_features, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
        self.head = nn.Sequential(nn.Linear(2 * hidden + N_PAIR, hidden), nn.ReLU(), nn.Linear(hidden, 1))
        self.none = nn.Sequential(nn.Linear(hidden, 32), nn.ReLU(), nn.Linear(32, 1))

    def forward(self, text: torch.Tensor, feats: torch.Tensor, valid: torch.Tensor, pair: torch.Tensor) -> torch.Tensor:
        t = self.text(text)[:, None, :].expand(-1, feats.shape[1], -1)
        f = self.feat(feats)
        scores = self.head(torch.cat([t * f, t + f, pair], -1)).squeeze(-1).masked_fill(~valid, -1e4)
        return torch.cat([scores, self.none(self.text(text))], 1)


@dataclass(frozen=True)
class Match:
    """A prompt's grounding: the chosen proposal (None: none of them), its probability, and every proposal's."""

    choice: int | None
    confidence: float
    probs: np.ndarray  # (K,) each proposal's probability; 1 - probs.sum() is none's


class GroundingModel:
    """Trained :class:`Matcher` members (an ensemble: their probabilities averaged) with what they were trained on;
    ``match`` is its one use."""

    def __init__(self, net: Matcher | Sequence[Matcher], info: dict) -> None:
        self.nets = [net] if isinstance(net, Matcher) else list(net)
        if not self.nets:
            raise ValueError("a grounding model needs at least one matcher")
        for member in self.nets:
            member.eval()
        self.info = info

    @property
    def net(self) -> Matcher:
        """The first member (its text width and size are every member's)."""
        return self.nets[0]

    def match(self, text: np.ndarray | torch.Tensor, feats: np.ndarray, pair: np.ndarray) -> Match:
        """Which proposal (``feats`` ``(K, F)``, ``pair`` ``(K, P)``) the prompt embedded as ``text`` ``(D,)`` names, or none."""
        if len(feats) == 0:
            return Match(None, 0.0, np.zeros(0))
        with torch.inference_mode():
            t = torch.as_tensor(np.asarray(text, np.float32)).reshape(1, -1)
            f = torch.as_tensor(np.asarray(feats, np.float32))[None]
            q = torch.as_tensor(np.asarray(pair, np.float32))[None]
            valid = torch.ones(1, len(feats), dtype=torch.bool)
            p = torch.stack([torch.softmax(m(t, f, valid, q), 1)[0] for m in self.nets]).mean(0).numpy().astype(np.float64)
        best = int(np.argmax(p))
        return Match(None if best == len(feats) else best, float(p[best]), p[:-1])

    def to_payload(self) -> dict:
        """What a checkpoint stores under ``"grounding"`` (plain containers and tensors; loads with ``weights_only``)."""
        return {"format": FORMAT, "features": list(FEATURES) + list(PAIR_FEATURES), "text_dim": self.net.text_dim,
                "hidden": self.net.hidden, "info": dict(self.info),
                "states": [{k: v.detach().cpu() for k, v in m.state_dict().items()} for m in self.nets]}

    @classmethod
    def from_payload(cls, payload: dict) -> GroundingModel:
        """Rebuild from :meth:`to_payload`'s dict; ValueError when it is another format or other features."""
        if not isinstance(payload, dict) or payload.get("format") not in (FORMAT, FORMAT_ONE):
            raise ValueError(f"not a matcher file ({FORMAT})")
        if payload.get("features") != list(FEATURES) + list(PAIR_FEATURES):
            raise ValueError("trained on other proposal features than this version computes")
        nets = []
        for state in payload["states"] if payload["format"] == FORMAT else [payload["state"]]:
            net = Matcher(int(payload["text_dim"]), N_FEATURES, int(payload["hidden"]))
            net.load_state_dict(state)
            nets.append(net)
        return cls(nets, dict(payload.get("info", {})))

    def save(self, path: str | os.PathLike) -> Path:
        """A matcher file of its own (training's output; a checkpoint carries it with ``lgrasp6d train-matcher``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(self.to_payload(), path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> GroundingModel:
        try:
            payload = torch.load(Path(path), map_location="cpu", weights_only=True)
        except Exception as exc:  # a damaged or foreign file
            raise CheckpointError(f"{path}: not a readable matcher file ({type(exc).__name__})") from None
        try:
            return cls.from_payload(payload)
        except (ValueError, RuntimeError, KeyError, TypeError) as exc:
            raise CheckpointError(f"{path}: {exc}") from None
