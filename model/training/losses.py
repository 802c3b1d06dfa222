"""The training objective: the paper's noise and negative-embedding losses, plus our grounding term.

Kept apart from sampling (:mod:`model.sampling.diffusion`) as Diffusion Policy keeps its loss beside the
policy, not inside the sampler: the training loop (:mod:`model.training.train`) is its only caller.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from model.sampling.diffusion import Schedule, generator_device, gaussian
from model.network.network import GRASP_DIM, LGrasp6DNet, SceneContext


@dataclass
class Losses:
    """The training objective and its parts (``total`` carries the gradient)."""

    total: torch.Tensor
    noise: torch.Tensor
    negative: torch.Tensor
    ground: torch.Tensor | None = None
    branch: torch.Tensor | None = None  # the negative branch's noise loss (other objects' grasps under t~)
    branch_ground: torch.Tensor | None = None  # its attention on the other objects' tokens
    segment: torch.Tensor | None = None  # the segmentation head's loss (prompt, prompt-free and t~ rows)


@dataclass
class SegmentTargets:
    """The segmentation head's targets over the fine centroids ``(B, m)``: on the prompted object,
    on any object (the prompt-free rows' target), on the other objects (t~'s), and the term's weight."""

    prompt: torch.Tensor
    any: torch.Tensor
    weight: float = 1.0

    @property
    def others(self) -> torch.Tensor:
        return self.any & ~self.prompt


POS_WEIGHT = 3.0  # an object holds ~3 % of the centroids: its positives count this much more


@dataclass
class NegativeTargets:
    """What trains the branch that receives t~: grasps of the scene's *other* objects, and their tokens.

    ``grasps`` ``(B, G, 7)`` (each drawn from a random other object of the row's scene), ``has``
    ``(B,)`` (rows whose scene has another object with grasps), ``tokens`` ``(B, n)`` (scene tokens on
    any object but the prompted one; None skips the grounding), ``weight`` the term's weight.
    """

    grasps: torch.Tensor
    has: torch.Tensor
    tokens: torch.Tensor | None = None
    weight: float = 1.0


def training_loss(
    net: LGrasp6DNet,
    schedule: Schedule,
    points: torch.Tensor,
    g0: torch.Tensor,
    text: torch.Tensor,
    negatives: torch.Tensor,
    negatives_mask: torch.Tensor,
    *,
    generator: torch.Generator | None = None,
    p_uncond: float = 0.1,
    weights: tuple[float, float] = (0.9, 0.1),
    squared: bool = True,
    context: SceneContext | None = None,
    token_targets: torch.Tensor | None = None,
    ground_weight: float = 0.0,
    token_any: torch.Tensor | None = None,
    other: NegativeTargets | None = None,
    segment: SegmentTargets | None = None,
) -> Losses:
    """0.9 * noise MSE + 0.1 * min over the scene's other prompts of ||t~ - t_i||^2.

    ``points`` ``(B, N, 6)``; ``g0`` ``(B, G, 7)`` grasps of the prompted object (G per scene, so the
    scene encoder runs once per scene); ``text`` ``(B, D)``; ``negatives`` ``(B, M, D)`` the other
    objects' prompt embeddings with ``negatives_mask`` ``(B, M)`` (True = present). Scenes without
    negatives add nothing to the negative term. Each grasp draws t in 1..T and drops the prompt
    with probability ``p_uncond``. ``squared=False`` is the reference code's plain L2 distance.
    ``context`` replaces encoding ``points`` when the scene encoder is frozen and its tokens cached.

    ``token_targets`` ``(B, n)`` (True where a scene token lies on the prompted object) adds our
    grounding term, weighted ``ground_weight``: ``-log`` of the attention mass, averaged over the
    heads, that each prompted query puts on those tokens. It tells the cross-attention directly
    which tokens the prompt names, a signal the noise loss gives only weakly and slowly; rows with
    the prompt dropped or no token on the object add nothing. ``token_any`` ``(B, n)`` (tokens on
    any object) gives the prompt-dropped rows a target too: the prompt-free model grasps *some*
    object, and negative guidance starts from its prediction.

    ``other`` trains the negative branch (the paper trains t~ only to be near another prompt's
    embedding): the denoiser conditioned on t~ = negative_net(mean(tokens) - t) must predict the
    noise of the *other* objects' grasps, with the gradient reaching the negative head, and (with
    ``ground_weight``) its queries' attention is grounded on the other objects' tokens. Then
    eps(t) - eps(t~) points from the other objects towards the named one, as guidance assumes.

    ``segment`` trains a segmenting network's head (:meth:`LGrasp6DNet.segment_logits`) with a
    class-weighted binary cross-entropy on the fine centroids: the prompt's logits against the
    prompted object, the dropped prompt's (zero text) against any object, t~'s against the others,
    the branches the sampler segments with. It is dense supervision: 512 labels a pair.
    """
    B, G, _ = g0.shape
    device = g0.device
    if context is None:
        context = net.encode_scene(points, generator=generator)
    t, noise, g_t = _noised(schedule, g0, generator)
    keep = (torch.rand((B, G, 1), generator=generator, device=generator_device(generator, device)) >= p_uncond).to(device)
    grounded = token_targets is not None and ground_weight > 0
    out = net.predict_noise(g_t, t, text.unsqueeze(1), context, text_mask=keep.to(text.dtype), with_attention=grounded)
    eps, attention = out if grounded else (out, None)
    noise_loss = torch.mean((eps - noise) ** 2)
    ground_loss = None
    if grounded:
        wanted = token_targets.unsqueeze(1).expand(-1, G, -1)  # (B, G, n)
        if token_any is not None:
            wanted = torch.where(keep, wanted, token_any.unsqueeze(1))
        ground_loss = _grounding(attention, wanted, wanted.any(-1) & (keep.squeeze(-1) | (token_any is not None)))

    predicted = net.negative_embedding(context, text)  # (B, D)
    dist = (predicted.unsqueeze(1) - negatives).pow(2).sum(-1)  # (B, M)
    if not squared:
        dist = dist.clamp_min(1e-12).sqrt()
    dist = dist.masked_fill(~negatives_mask, float("inf")).amin(1)
    has = negatives_mask.any(1)
    negative_loss = dist[has].mean() if bool(has.any()) else predicted.sum() * 0.0
    total = weights[0] * noise_loss + weights[1] * negative_loss
    if ground_loss is not None:
        total = total + ground_weight * ground_loss
        ground_loss = ground_loss.detach()
    branch = branch_ground = None
    if other is not None and other.weight > 0 and bool(other.has.any()):
        branch, branch_ground = _negative_branch(net, schedule, context, predicted, other, generator, ground_weight)
        total = total + other.weight * (branch + (ground_weight * branch_ground if branch_ground is not None else 0.0))
        branch = branch.detach()
        branch_ground = None if branch_ground is None else branch_ground.detach()
    segment_loss = None
    if segment is not None and segment.weight > 0:
        segment_loss = _segmentation(net, context, text, predicted, segment)
        total = total + segment.weight * segment_loss
        segment_loss = segment_loss.detach()
    return Losses(total, noise_loss.detach(), negative_loss.detach(), ground_loss, branch, branch_ground, segment_loss)


def _segmentation(net: LGrasp6DNet, context: SceneContext, text: torch.Tensor, negative: torch.Tensor,
                  targets: SegmentTargets) -> torch.Tensor:
    """Mean class-weighted BCE of the prompt, prompt-free and t~ segmentations ``(B, 3, m)`` against their masks."""
    texts = torch.stack([text, torch.zeros_like(text), negative], 1)  # (B, 3, D)
    logits = net.segment_logits(context, texts)
    return segmentation_bce(logits, torch.stack([targets.prompt, targets.any, targets.others], 1))


def segmentation_bce(logits: torch.Tensor, wanted: torch.Tensor) -> torch.Tensor:
    """Mean BCE of segmentation logits against boolean masks of the same shape, positives weighted POS_WEIGHT."""
    wanted = wanted.to(logits.dtype)
    weight = torch.where(wanted > 0, POS_WEIGHT, 1.0)
    return F.binary_cross_entropy_with_logits(logits, wanted, weight=weight)


def _negative_branch(
    net: LGrasp6DNet, schedule: Schedule, context: SceneContext, negative: torch.Tensor, other: NegativeTargets,
    generator: torch.Generator | None, ground_weight: float,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Noise loss (and attention grounding) of the other objects' grasps under the learned negative ``(B, D)``."""
    G = other.grasps.shape[1]
    t, noise, g_t = _noised(schedule, other.grasps, generator)
    grounded = other.tokens is not None and ground_weight > 0
    out = net.predict_noise(g_t, t, negative.unsqueeze(1), context, with_attention=grounded)
    eps, attention = out if grounded else (out, None)
    rows = other.has
    loss = ((eps - noise) ** 2)[rows].mean()
    ground = None
    if grounded:
        counted = (rows & other.tokens.any(-1)).unsqueeze(1).expand(-1, G)  # (B, G)
        ground = _grounding(attention, other.tokens.unsqueeze(1).expand(-1, G, -1), counted)
    return loss, ground


def _noised(schedule: Schedule, g0: torch.Tensor,
            generator: torch.Generator | None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A step t in 1..T and noise per grasp of ``g0`` ``(B, G, 7)``, and the noised grasps."""
    B, G, _ = g0.shape
    t = torch.randint(1, schedule.T + 1, (B, G), generator=generator, device=generator_device(generator, g0.device)).to(g0.device)
    noise = gaussian((B, G, GRASP_DIM), generator, g0.device, g0.dtype)
    return t, noise, schedule.q_sample(g0, t, noise)


def _grounding(attention: torch.Tensor, wanted: torch.Tensor, rows: torch.Tensor) -> torch.Tensor:
    """Mean ``-log`` of the head-averaged attention mass (``attention`` ``(B, heads, G, n)``) on the
    ``wanted`` tokens ``(B, G, n)``, over the queries in ``rows`` ``(B, G)``; zero (with a graph) when none."""
    mass = (attention.mean(1) * wanted.to(attention.dtype)).sum(-1)  # (B, G)
    return -torch.log(mass[rows].clamp_min(1e-6)).mean() if bool(rows.any()) else mass.sum() * 0.0
