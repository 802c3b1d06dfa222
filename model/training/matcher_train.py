"""Train the grounding matcher (:mod:`model.grounding.matcher`) on labelled scenes: present and absent prompts.

Each scene's proposals (:func:`model.grounding.proposals.propose`) and their features are computed
once. A labelled prompt's targets are the proposals that overlap its object with an IoU of at least
``MATCH_IOU`` (several groupings often find the same object; a prompt no proposal covers is scored
but not trained on); prompts drawn from other scenes that name nothing there
(:class:`model.grounding.absent.AbsentPrompts`) have *none* as their target. The loss is the negative
log of the probability the softmax over the proposals and *none* gives the targets together.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import json
import os
from pathlib import Path

import numpy as np
import torch

from model.grounding.absent import AbsentPrompts
from model.grounding.colour_words import colour_pair_features
from model.grounding.features import proposal_features, srgb_to_lab
from model.grounding.matcher import HIDDEN, N_PAIR, GroundingModel, Matcher
from model.evaluation.grounding_eval import MATCH_IOU
from model.grounding.proposals import overlaps, propose

ABSENT_PER_SCENE = 3
MEMBERS = 1  # matchers in the ensemble train-matcher fits by default


@dataclass
class MatcherData:
    """Scenes' proposal features and the examples over them: (scene, prompt, targets): the proposals that are the named
    object, ``(K,)`` (the scene's proposal count) for *none*, or ``()`` for a labelled object no proposal covers."""

    feats: list[np.ndarray] = field(default_factory=list)
    masks: list[np.ndarray] = field(default_factory=list)
    scene_ids: list[str] = field(default_factory=list)
    examples: list[tuple[int, str, tuple[int, ...]]] = field(default_factory=list)
    pairs: list[np.ndarray] = field(default_factory=list)  # each example's (K, P) prompt-proposal features

    def __len__(self) -> int:
        return len(self.examples)


def build_data(dataset, scene_ids: Sequence[str], rng: np.random.Generator, absent_per_scene: int = ABSENT_PER_SCENE,
               absent_pool: Sequence[str] | None = None, progress: Callable[[int], None] | None = None) -> MatcherData:
    """Proposals, features and examples of ``scene_ids`` of ``dataset`` (anything with load_points/prompts/mask);
    absent prompts are drawn from ``absent_pool`` (default: the scenes' own prompts)."""
    data, prompts_of = MatcherData(), {}
    for sid in scene_ids:
        prompts_of[sid] = dataset.load_prompts(sid) or []
    absent = AbsentPrompts([p for ps in prompts_of.values() for p in ps] if absent_pool is None else absent_pool)
    for sid in scene_ids:
        points, prompts = dataset.load_points(sid), prompts_of[sid]
        found = propose(points)
        index = len(data.feats)
        lab = srgb_to_lab(points[:, 3:6])
        data.feats.append(proposal_features(points, found.masks, found.plane))
        data.masks.append(found.masks)
        data.scene_ids.append(sid)
        for i, prompt in enumerate(prompts):
            mask = dataset.load_mask(sid, i, len(points))
            if mask is None:
                continue
            overlap = overlaps(found.masks, mask.astype(bool))
            data.examples.append((index, prompt, tuple(int(k) for k in np.flatnonzero(overlap >= MATCH_IOU))))
            data.pairs.append(colour_pair_features(prompt, lab, found.masks))
        for prompt in absent.draw(prompts, absent_per_scene, rng):
            data.examples.append((index, prompt, (found.count,)))
            data.pairs.append(colour_pair_features(prompt, lab, found.masks))
        if progress is not None:
            progress(1)
    return data


def save_data(data: MatcherData, path: str | os.PathLike) -> Path:
    """``data`` without its masks (training does not read them) as one ``.npz``: a second run skips the proposals."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    examples = json.dumps({"scenes": data.scene_ids, "examples": [[s, p, list(t)] for s, p, t in data.examples]})
    np.savez_compressed(path, feats=np.concatenate(data.feats) if data.feats else np.zeros((0, 0)),
                        feat_counts=np.array([len(f) for f in data.feats], np.int64),
                        pairs=np.concatenate(data.pairs) if data.pairs else np.zeros((0, 0)),
                        examples=np.frombuffer(examples.encode(), np.uint8))
    return path


def load_data(path: str | os.PathLike) -> MatcherData:
    """What :func:`save_data` wrote (masks empty)."""
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(z["examples"].tobytes().decode())
        counts = z["feat_counts"]
        feats = np.split(z["feats"], np.cumsum(counts)[:-1]) if len(counts) else []
        examples = [(int(s), str(p), tuple(int(k) for k in t)) for s, p, t in meta["examples"]]
        pair_counts = [len(feats[s]) for s, _, _ in examples]
        pairs = np.split(z["pairs"], np.cumsum(pair_counts)[:-1]) if examples else []
    return MatcherData(list(feats), [], list(meta["scenes"]), examples, list(pairs))


def _batch(data: MatcherData, rows: Sequence[int], text: dict[str, np.ndarray]):
    k = max(len(data.feats[data.examples[r][0]]) for r in rows)
    feats = np.zeros((len(rows), k, data.feats[0].shape[1] if data.feats else 0), np.float32)
    valid = np.zeros((len(rows), k), bool)
    pair = np.zeros((len(rows), k, N_PAIR), np.float32)
    target = np.zeros((len(rows), k + 1), bool)
    for j, r in enumerate(rows):
        scene, _, targets = data.examples[r]
        f = data.feats[scene]
        feats[j, : len(f)], valid[j, : len(f)], pair[j, : len(f)] = f, True, data.pairs[r]
        for t in targets:
            target[j, k if t == len(f) else t] = True  # none is the last logit whatever the padding
    t = np.stack([text[data.examples[r][1]] for r in rows]).astype(np.float32)
    return torch.as_tensor(t), torch.as_tensor(feats), torch.as_tensor(valid), torch.as_tensor(pair), torch.as_tensor(target)


def target_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean of -log P(targets), P the softmax over each row's logits and the targets' probabilities summed."""
    return (torch.logsumexp(logits, 1) - torch.logsumexp(logits.masked_fill(~target, -1e9), 1)).mean()


def train_matcher(data: MatcherData, text: dict[str, np.ndarray], *, epochs: int = 40, batch: int = 64, lr: float = 1e-3,
                  hidden: int = HIDDEN, weight_decay: float = 1e-4, seed: int = 0, members: int = 1, info: dict | None = None,
                  log: Callable[[str], None] | None = None) -> GroundingModel:
    """A :class:`GroundingModel` of ``members`` matchers fitted to ``data`` (seeds ``seed``, ``seed + 1``, ...: their
    averaged probabilities vary less from one training run to the next); ``text`` maps each prompt to its embedding."""
    usable = np.array([r for r, (_, _, t) in enumerate(data.examples) if t])
    nets = [_fit(data, text, usable, epochs, batch, lr, hidden, weight_decay, seed + k,
                 None if log is None else (lambda line, k=k: log(f"member {k + 1}/{members}, {line}")))
            for k in range(members)]
    return GroundingModel(nets, dict(info or {}, examples=len(usable), scenes=len(data.feats), epochs=epochs, seed=seed,
                                     members=members))


def _fit(data: MatcherData, text: dict[str, np.ndarray], usable: np.ndarray, epochs: int, batch: int, lr: float,
         hidden: int, weight_decay: float, seed: int, log: Callable[[str], None] | None) -> Matcher:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = Matcher(len(next(iter(text.values()))), hidden=hidden)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=weight_decay)
    for epoch in range(epochs):
        order = usable[rng.permutation(len(usable))]
        total = 0.0
        for start in range(0, len(order), batch):
            t, f, v, q, y = _batch(data, order[start:start + batch], text)
            loss = target_loss(net(t, f, v, q), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(y)
        if log is not None:
            log(f"epoch {epoch + 1}/{epochs}: loss {total / max(len(usable), 1):.4f}")
    return net
