"""The paper's split of a dataset's scenes: sorted by name, the first 80 % train, the last 20 % test."""

from __future__ import annotations

from typing import Literal, Sequence

from model.errors import LGrasp6DError

Split = Literal["train", "test", "all"]
TRAIN_FRACTION = 0.8


def split_ids(scene_ids: Sequence[str], split: Split) -> list[str]:
    """Scenes sorted by name, first 80 % train, last 20 % test (the paper's protocol)."""
    ids = sorted(scene_ids)
    cut = int(round(len(ids) * TRAIN_FRACTION))
    if split == "all":
        return ids
    if split == "train":
        return ids[:cut]
    if split == "test":
        return ids[cut:]
    raise LGrasp6DError(f"unknown split {split!r} (train, test or all)")
