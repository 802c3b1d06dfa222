"""Restrict sampling to one object: the fine centroids of an encoded scene that lie on a mask over its points.

A segmenting checkpoint's anchor places grasps on the fine centroids its head gives to the prompt
(:meth:`model.network.network.LGrasp6DNet.anchor_noise`); a target chosen by the grounding or by the
user replaces that choice (:func:`model.sampling.diffusion.sample`'s ``target``).
"""

from __future__ import annotations

import numpy as np
import torch

from model.errors import InputError
from model.geometry.grasp import TRANSLATION_SCALE


def centroid_target(points: np.ndarray, mask: np.ndarray, scene) -> torch.Tensor:
    """``(m,)`` bool: the fine centroids of ``scene`` (an ``EncodedScene`` of ``points`` ``(N, 6)``) on ``mask`` ``(N,)``.

    A centroid is a cloud point (farthest-point sampling), so it is on the object when its nearest
    point is; an object too small to hold one takes the centroids nearest to its points.
    """
    if scene.context.fine_positions is None:
        raise InputError("this checkpoint has no segmentation head to restrict sampling to a target")
    mask = np.asarray(mask, bool).reshape(-1)
    pts = torch.from_numpy(np.ascontiguousarray(points[:, :3], np.float32))
    centres = scene.context.fine_positions[0].float().cpu() / TRANSLATION_SCALE + torch.from_numpy(scene.origin).float()
    inside = torch.from_numpy(mask)[torch.cdist(centres, pts).argmin(1)]
    if not inside.any() and mask.any():
        inside[torch.cdist(pts[torch.from_numpy(mask)], centres).argmin(1)] = True
    return inside
