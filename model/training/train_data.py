"""Training data: batches that hold several grasps per scene.

Each batch row is one (scene, prompted object): the scene's points, K grasp vectors of that
object (so the scene encoder runs once per scene per step), the prompt's embedding, the
embeddings of the other objects' prompts in the scene (the negative-prompt targets, masked
where a scene has fewer), and K grasps of the scene's other objects (what the branch that
receives the learned negative t~ is trained to grasp; ``other_mask`` False where there are none).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch

from model.errors import LGrasp6DError
from model.io.ga6d_io import Dataset
from model.geometry.grasp import canonical_poses, poses_to_centred, poses_to_vectors
from model.io.splits import Split, split_ids  # noqa: F401 (Split: re-exported for the loaders' callers)

@dataclass
class Pair:
    """One prompted object of one scene with everything training needs."""

    scene_id: str
    obj: int
    prompt: str
    negatives: list[str]
    grasps: np.ndarray  # (M, 7) float32


@dataclass
class Batch:
    points: torch.Tensor  # (B, N, 6)
    grasps: torch.Tensor  # (B, K, 7)
    text: torch.Tensor  # (B, D)
    negatives: torch.Tensor  # (B, Mneg, D)
    negative_mask: torch.Tensor  # (B, Mneg) bool, True where a negative exists
    other_grasps: torch.Tensor  # (B, K, 7): each a grasp of a random other object of the row's scene
    other_mask: torch.Tensor  # (B,) bool, True where the scene has another object with grasps

    def to(self, device: torch.device | str) -> "Batch":
        """The same batch on ``device``."""
        return Batch(*(t.to(device) for t in (self.points, self.grasps, self.text, self.negatives, self.negative_mask,
                                              self.other_grasps, self.other_mask)))


class PairDataset:
    """Every (scene, object) with a prompt, a point cloud and grasps; scenes are held in memory once read.

    ``canonical``: train on :func:`model.geometry.grasp.canonical_poses` (one pose per symmetric grasp).
    ``representation``: ``"se3"`` (the paper's 7-D log) or ``"centred"`` (:func:`model.geometry.grasp.poses_to_centred`).
    """

    def __init__(self, dataset: Dataset, split: Split = "train", max_scenes: int | None = None, canonical: bool = False,
                 representation: str = "se3") -> None:
        self.dataset = dataset
        self.pairs: list[Pair] = []
        self._points: dict[str, np.ndarray] = {}
        self._masks: dict[tuple[str, int], np.ndarray] = {}
        self._objects: dict[str, np.ndarray] = {}
        ids = split_ids(dataset.scene_ids(), split)
        for sid in ids[:max_scenes] if max_scenes else ids:
            files = dataset.files(sid)
            if files.pc is None or files.prompts is None or not files.grasps:
                continue
            scene = dataset.load_scene(sid)
            for i, g in sorted(scene.grasps.items()):
                if i >= len(scene.prompts) or len(g.widths) == 0:
                    continue
                others = [p for j, p in enumerate(scene.prompts) if j != i]
                poses = canonical_poses(g.poses) if canonical else g.poses
                if representation == "centred":
                    vectors = poses_to_centred(poses, g.widths, scene.points[:, :3].mean(0)).astype(np.float32)
                else:
                    vectors = poses_to_vectors(poses, g.widths).astype(np.float32)
                self.pairs.append(Pair(sid, i, scene.prompts[i], others, vectors))
                if i in scene.masks:
                    self._masks[(sid, i)] = np.asarray(scene.masks[i], bool)
            self._points[sid] = scene.points.astype(np.float32)
            union = np.zeros(len(scene.points), bool)
            for m in scene.masks.values():
                if np.shape(m) == union.shape:
                    union |= np.asarray(m, bool)
            self._objects[sid] = union
        if not self.pairs:
            raise LGrasp6DError(f"{dataset.root}: no scene in the {split} split has a point cloud, prompts and grasps")
        self._by_scene: dict[str, list[int]] = {}
        for k, pair in enumerate(self.pairs):
            self._by_scene.setdefault(pair.scene_id, []).append(k)

    def __len__(self) -> int:
        return len(self.pairs)

    def prompts(self) -> list[str]:
        """Every distinct prompt used as a condition or a negative, for embedding once."""
        seen = dict.fromkeys(p for pair in self.pairs for p in [pair.prompt, *pair.negatives])
        return list(seen)

    def points(self, scene_id: str) -> np.ndarray:
        return self._points[scene_id]

    def mask(self, pair: Pair) -> np.ndarray:
        """The prompted object's point mask ``(N,)`` bool (all False when the scene has none for it)."""
        mask = self._masks.get((pair.scene_id, pair.obj))
        n = len(self._points[pair.scene_id])
        return mask if mask is not None and mask.shape == (n,) else np.zeros(n, bool)

    def objects_mask(self, scene_id: str) -> np.ndarray:
        """``(N,)`` bool: the points of any object of the scene (what the prompt-free model may grasp)."""
        return self._objects.get(scene_id, np.zeros(len(self._points[scene_id]), bool))

    def batch(
        self,
        indices: Sequence[int],
        grasps_per_pair: int,
        embed: Callable[[list[str]], torch.Tensor],
        rng: np.random.Generator,
        with_points: bool = True,
        with_others: bool = False,
    ) -> Batch:
        """Collate pairs: K grasps drawn (with replacement when an object has fewer) per pair.

        ``with_points=False`` leaves ``points`` empty ``(B, 0, 6)``: a frozen encoder's cached tokens
        stand in for them, so the clouds need not be copied every step. ``with_others`` fills
        ``other_grasps`` (it draws from ``rng``, so it is off unless the negative branch is trained).
        """
        pairs = [self.pairs[i] for i in indices]
        if with_points:
            points = torch.from_numpy(np.stack([self._points[p.scene_id] for p in pairs]))
        else:
            points = torch.empty(len(pairs), 0, 6)
        grasps = torch.from_numpy(
            np.stack([p.grasps[rng.choice(len(p.grasps), grasps_per_pair, replace=len(p.grasps) < grasps_per_pair)] for p in pairs])
        )
        text = embed([p.prompt for p in pairs])
        others = torch.zeros_like(grasps)
        has_other = torch.zeros(len(pairs), dtype=torch.bool)
        for row, i in enumerate(indices if with_others else ()):
            mates = [k for k in self._by_scene[self.pairs[i].scene_id] if k != i]
            if mates:
                picks = rng.choice(mates, grasps_per_pair)  # each grasp from a random other object
                others[row] = torch.from_numpy(np.stack([self.pairs[k].grasps[rng.integers(len(self.pairs[k].grasps))] for k in picks]))
                has_other[row] = True
        n_neg = max(1, max(len(p.negatives) for p in pairs))
        negatives = torch.zeros(len(pairs), n_neg, text.shape[1], dtype=text.dtype)
        mask = torch.zeros(len(pairs), n_neg, dtype=torch.bool)
        for row, p in enumerate(pairs):
            if p.negatives:
                negatives[row, : len(p.negatives)] = embed(p.negatives)
                mask[row, : len(p.negatives)] = True
        return Batch(points, grasps, text, negatives, mask, others, has_other)
