"""Training loop of the grasp evaluator, and the figures that say whether it works (precision, recall, AUC)."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from model.network.evaluator import EvaluatorConfig, EvaluatorNet
from model.training.evaluator_data import EvaluatorData, batch


@dataclass
class EvaluatorRun:
    """A trained net, its loss per epoch and its validation figures (empty without validation data)."""

    net: EvaluatorNet
    losses: list[float] = field(default_factory=list)
    validation: dict[str, Any] = field(default_factory=dict)


def classification_figures(probs: np.ndarray, labels: np.ndarray, threshold: float = 0.5) -> dict[str, float]:
    """Precision, recall, accuracy at ``threshold``, ROC AUC, and the positive rate, for ``(N,)`` scores and labels."""
    probs, labels = np.asarray(probs, float), np.asarray(labels, bool)
    pred = probs >= threshold
    tp, fp, fn = int((pred & labels).sum()), int((pred & ~labels).sum()), int((~pred & labels).sum())
    pos, neg = int(labels.sum()), int((~labels).sum())
    ranks = np.argsort(np.argsort(probs, kind="stable"), kind="stable") + 1
    auc = float((ranks[labels].sum() - pos * (pos + 1) / 2) / (pos * neg)) if pos and neg else float("nan")
    return {
        "precision": tp / (tp + fp) if tp + fp else float("nan"),
        "recall": tp / (tp + fn) if tp + fn else float("nan"),
        "accuracy": float((pred == labels).mean()) if len(labels) else float("nan"),
        "auc": auc,
        "positive_rate": float(labels.mean()) if len(labels) else float("nan"),
        "examples": int(len(labels)),
    }


@torch.inference_mode()
def predict(net: EvaluatorNet, data: EvaluatorData, batch_size: int = 2048) -> np.ndarray:
    """P(success) for every row of ``data``."""
    net.eval()
    out = []
    for lo in range(0, len(data), batch_size):
        f, v, e, t, tok, si, _ = batch(data, np.arange(lo, min(lo + batch_size, len(data))))
        out.append(torch.sigmoid(net(f, v, e, t, tok, si)).numpy())
    return np.concatenate(out) if out else np.zeros(0)


def train(train_data: EvaluatorData, val_data: EvaluatorData | None = None, *, epochs: int = 8, batch_size: int = 512,
          lr: float = 1e-3, weight_decay: float = 1e-4, seed: int = 0, progress: bool | None = None,
          config: EvaluatorConfig | None = None) -> EvaluatorRun:
    """Binary cross-entropy on grasp success, Adam with a cosine schedule; same seed, same weights."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = EvaluatorNet(config or EvaluatorConfig(text_dim=train_data.texts.shape[1]))
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=weight_decay)
    steps = epochs * max(1, len(train_data) // batch_size)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    loss_fn = nn.BCEWithLogitsLoss()
    run = EvaluatorRun(net)
    bar = tqdm(total=steps, desc="evaluator", unit="step", file=sys.stderr, disable=(None if progress is None else not progress))
    for _ in range(epochs):
        net.train()
        perm = rng.permutation(len(train_data))
        total, count = 0.0, 0
        for lo in range(0, len(perm) - batch_size + 1, batch_size):
            f, v, e, t, tok, si, y = batch(train_data, perm[lo : lo + batch_size])
            loss = loss_fn(net(f, v, e, t, tok, si), y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            opt.step()
            sched.step()
            total, count = total + loss.item(), count + 1
            bar.update()
        run.losses.append(total / max(count, 1))
        bar.set_postfix(loss=f"{run.losses[-1]:.3f}")
    bar.close()
    net.eval()
    if val_data is not None and len(val_data):
        run.validation = classification_figures(predict(net, val_data), val_data.labels)
    return run
