"""The LGrasp6D denoiser: scene tokens, grasp/text/time query, cross-attention, noise and negative heads.

Module names and shapes follow the reference (``../shared/notes/reference-state-dict.txt``) with
the width ``D`` of the text encoder (512 for CLIP, where a converted checkpoint loads by stripping
the ``noise_predictor.`` prefix; 384 for MiniLM):

* ``grasp_encoder.net``: Linear 7->64, ReLU, Linear 64->256, ReLU, Linear 256->D
* ``time_encoder``: sinusoidal 64-D (32 sin, 32 cos, frequencies exp(-ln(1e4) i / 31))
* ``grasp_pos_prompt_time_net``: Linear(D+64, D), LayerNorm, ReLU, Linear(D, D) on
  ``concat(grasp_emb + masked text_emb, time_emb)``: the attention query
* ``cross_attention``: ``nn.MultiheadAttention(D, 4, batch_first=True)`` over the 128 scene tokens
* ``final_net``: Linear(D, 128), LayerNorm, ReLU, Linear(128, 7) on attention output + query
* ``negative_net``: Linear(D, D), LayerNorm, ReLU, Linear(D, D) on ``mean(tokens) - t``: the
  learned negative prompt embedding t~
* ``token_local`` (only with ``local_tokens=True``, our addition, not in the reference):
  Linear(422, D), LayerNorm, ReLU, Linear(D, D) on each token's local description (its centroid's
  ``sa1``/``sa2`` features, colour and position, :class:`~model.network.pointnet2.PointNet2Encoder`),
  added to the token. The last layer starts at zero, so a network without it is the same network.
* ``anchor`` (our addition; needs ``local_tokens`` and the schedule, :meth:`LGrasp6DNet.set_schedule`):
  the grasp-centre part of the predicted noise is the exact posterior-mean noise of a prior built
  from the attention ``pi`` (averaged over heads) and the token positions ``p_k``, plus
  ``final_net``'s output as a residual. The network then has to *find* the object (attention),
  not also learn to turn a position into noise at every step. Two priors (``ANCHOR_MODES``):
  ``"mean"``, N(sum_k pi_k p_k, s^2) — when attention splits between two objects the grasps aim
  between them, and on a bowl the mean of the rim is its empty centre; ``"mixture"``,
  sum_k pi_k N(p_k, s^2) — each grasp commits to one token, so every branch, the prompt-free one
  included, is multi-modal. ``s`` is ``ANCHOR_SPREAD``.
* ``segment`` (our addition; needs ``anchor``): a text-conditioned segmentation head over the 512
  ``sa2`` centroids (about 15 an object, where the 128 tokens give an object 3-4): ``seg_point``
  (an MLP like ``token_local``) describes each centroid once per scene, ``seg_text`` projects the
  prompt, and their scaled dot product plus ``seg_bias`` is the logit that the centroid belongs to
  the named object (:meth:`LGrasp6DNet.segment_logits`; trained with the exact masks). The anchor
  then segments first and grasps second: its components are the centroids, each weighted by its
  parent token's attention (shared among that token's centroids) times its segmentation
  probability, so grasps commit to points of the named object at object scale.

The scene is encoded once (:meth:`LGrasp6DNet.encode_scene`) into a :class:`SceneContext` that also
holds the attention keys and values, projected once with the packed ``in_proj`` weights of the
``nn.MultiheadAttention`` module (so its parameters stay the loadable ones); every denoising step
then only projects its queries (:meth:`LGrasp6DNet.predict_noise`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from model.errors import InputError
from model.network.pointnet2 import LOCAL_CHANNELS, PointNet2Encoder

GRASP_DIM = 7
TIME_DIM = 64
HEADS = 4
CENTRE = slice(3, 6)  # the grasp-centre coordinates of the centred representation
ANCHOR_SPREAD = 0.2  # prior std of a grasp centre around its anchor, centred units (5x metres): 4 cm
ANCHOR_MODES = ("mean", "mixture")


class SinusoidalTimeEmbedding(nn.Module):
    """``t`` ``(...)`` -> ``(..., dim)``: ``[sin(t f_i), cos(t f_i)]``, ``f_i = exp(-ln(1e4) i / (dim/2 - 1))``."""

    def __init__(self, dim: int = TIME_DIM) -> None:
        super().__init__()
        half = dim // 2
        freqs = torch.exp(torch.arange(half, dtype=torch.float32) * -(math.log(10000.0) / (half - 1)))
        self.register_buffer("freqs", freqs, persistent=False)
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        arg = t.to(self.freqs.dtype).unsqueeze(-1) * self.freqs
        return torch.cat([arg.sin(), arg.cos()], -1)


class GraspEncoder(nn.Module):
    """The grasp MLP 7 -> 64 -> 256 -> D (``grasp_encoder.net`` in the reference)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(GRASP_DIM, 64), nn.ReLU(), nn.Linear(64, 256), nn.ReLU(), nn.Linear(256, dim)
        )

    def forward(self, g: torch.Tensor) -> torch.Tensor:
        return self.net(g)


def _mlp(dim_in: int, dim_hidden: int, dim_out: int) -> nn.Sequential:
    """Linear, LayerNorm, ReLU, Linear: the reference's head shape (indices 0, 1, 3 carry weights)."""
    return nn.Sequential(nn.Linear(dim_in, dim_hidden), nn.LayerNorm(dim_hidden), nn.ReLU(), nn.Linear(dim_hidden, dim_out))


@dataclass(frozen=True)
class SceneContext:
    """Everything about a batch of scenes that no denoising step changes.

    ``tokens`` ``(B, n, D)``; ``keys``/``values`` ``(B, heads, n, D/heads)`` (the attention's
    projections of the tokens); ``mean`` ``(B, D)`` (the scene embedding the negative head uses).
    """

    tokens: torch.Tensor
    keys: torch.Tensor
    values: torch.Tensor
    mean: torch.Tensor
    positions: torch.Tensor | None = None  # (B, n, 3) token centroids, centred units (local tokens only)
    fine_positions: torch.Tensor | None = None  # (B, m, 3) the sa2 centroids (segment only)
    fine_keys: torch.Tensor | None = None  # (B, m, D) their segmentation descriptions
    fine_parent: torch.Tensor | None = None  # (B, m) index of each one's nearest token
    fine_share: torch.Tensor | None = None  # (B, m) 1 / number of centroids sharing that token

    @property
    def batch(self) -> int:
        return self.tokens.shape[0]


class LGrasp6DNet(nn.Module):
    """The denoising network eps(g_t, S, t, step) and the negative prompt head t~(S, t)."""

    def __init__(self, dim: int = 384, heads: int = HEADS, local_tokens: bool = False, anchor: bool | str | None = None,
                 segment: bool = False) -> None:
        super().__init__()
        if dim % heads:
            raise InputError(f"width {dim} is not divisible by {heads} attention heads")
        self.anchor = anchor_mode(anchor)
        if self.anchor and not local_tokens:
            raise InputError("anchor needs local_tokens (the token positions)")
        if segment and not self.anchor:
            raise InputError("segment needs an anchor (the segmentation restricts where the anchor puts grasps)")
        self.segment = bool(segment)
        self.register_buffer("alpha_bars", None, persistent=False)
        self.dim = dim
        self.heads = heads
        self.local_tokens = local_tokens
        self.scene_encoder = PointNet2Encoder(dim)
        self.time_encoder = SinusoidalTimeEmbedding(TIME_DIM)
        self.grasp_encoder = GraspEncoder(dim)
        self.negative_net = _mlp(dim, dim, dim)
        self.grasp_pos_prompt_time_net = _mlp(dim + TIME_DIM, dim, dim)
        self.cross_attention = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.final_net = _mlp(dim, 128, GRASP_DIM)
        if local_tokens:
            self.token_local = _mlp(LOCAL_CHANNELS, dim, dim)
            nn.init.zeros_(self.token_local[3].weight)
            nn.init.zeros_(self.token_local[3].bias)
        if segment:
            self.seg_point = _mlp(LOCAL_CHANNELS, dim, dim)
            self.seg_text = nn.Linear(dim, dim)
            self.seg_bias = nn.Parameter(torch.zeros(1))

    def set_schedule(self, alpha_bars: torch.Tensor) -> None:
        """The schedule's alpha_bar_t ``(T + 1,)``, which ``anchor`` needs to turn a position into noise."""
        self.alpha_bars = alpha_bars.detach().to(torch.float32).to(self.final_net[0].weight.device)

    # -- once per scene -------------------------------------------------------------------------
    def encode_scene(
        self,
        points: torch.Tensor,
        *,
        generator: torch.Generator | None = None,
        fps_start: int | None = None,
    ) -> SceneContext:
        """Scene points ``(B, N, 6)`` -> :class:`SceneContext` (tokens, keys, values, mean)."""
        return self.context_from_tokens(*self.encode_tokens(points, generator=generator, fps_start=fps_start))

    def encode_tokens(
        self,
        points: torch.Tensor,
        *,
        generator: torch.Generator | None = None,
        fps_start: int | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The scene encoder's output: tokens ``(B, n, D)`` and, with ``local_tokens``, their local descriptions
        (with ``segment``, followed by the 512 fine centroids' descriptions: ``(B, n + 512, C)``)."""
        if not self.local_tokens:
            return self.scene_encoder(points, generator=generator, fps_start=fps_start), None
        return self.scene_encoder(points, generator=generator, fps_start=fps_start, with_local=True, with_fine=self.segment)

    def context_from_tokens(self, tokens: torch.Tensor, local: torch.Tensor | None = None) -> SceneContext:
        """Project tokens ``(B, n, D)`` (plus ``token_local(local)`` when given) to keys and values, once."""
        B, n, D = tokens.shape
        fine = None
        if local is not None:
            if not self.local_tokens:
                raise InputError("local token descriptions given to a network built without local_tokens")
            local, fine = local[:, :n], (local[:, n:] if local.shape[1] > n else None)  # fine centroids follow the tokens
            tokens = tokens + self.token_local(local)
        elif self.local_tokens:
            raise InputError("this network needs the tokens' local descriptions (local_tokens=True)")
        if self.segment and fine is None:
            raise InputError("this network segments the fine centroids: encode with encode_tokens (their descriptions follow the tokens')")
        _, w_k, w_v = self.cross_attention.in_proj_weight.chunk(3)
        _, b_k, b_v = self.cross_attention.in_proj_bias.chunk(3)
        split = (B, n, self.heads, D // self.heads)
        keys = F.linear(tokens, w_k, b_k).view(split).transpose(1, 2)
        values = F.linear(tokens, w_v, b_v).view(split).transpose(1, 2)
        positions = None if local is None else local[..., -3:]
        if not self.segment:
            return SceneContext(tokens, keys, values, tokens.mean(1), positions)
        fine_positions = fine[..., -3:]
        parent = torch.cdist(fine_positions, positions).argmin(-1)  # (B, m)
        counts = torch.zeros(B, n, dtype=tokens.dtype, device=tokens.device).scatter_add_(
            1, parent, torch.ones_like(parent, dtype=tokens.dtype))
        return SceneContext(tokens, keys, values, tokens.mean(1), positions, fine_positions, self.seg_point(fine), parent,
                            1.0 / counts.gather(1, parent))

    def segment_logits(self, context: SceneContext, text: torch.Tensor) -> torch.Tensor:
        """Logits ``(B, R, m)`` that each fine centroid belongs to what ``text`` ``(B, R, D)`` names (``segment`` only)."""
        if not self.segment:
            raise InputError("this network has no segmentation head")
        return self.fine_logits(context.fine_keys, text)

    def fine_logits(self, fine_keys: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """Logits ``(B, R, m)`` from the centroids' descriptions ``seg_point(fine)`` ``(B, m, D)`` (any subset of them)."""
        if not self.segment:
            raise InputError("this network has no segmentation head")
        query = self.seg_text(text)
        return query @ fine_keys.transpose(1, 2) / math.sqrt(self.dim) + self.seg_bias

    def negative_embedding(self, context: SceneContext, text: torch.Tensor) -> torch.Tensor:
        """The learned negative prompt t~ = negative_net(mean(tokens) - t) ``(B, D)`` for ``text`` ``(B, D)``."""
        return self.negative_net(context.mean - text)

    # -- every step -----------------------------------------------------------------------------
    def query(self, g_t: torch.Tensor, step: torch.Tensor, text: torch.Tensor) -> torch.Tensor:
        """Fused grasp/text/time feature ``(..., D)``: the attention query. ``text`` is already masked."""
        fused = torch.cat([self.grasp_encoder(g_t) + text, self.time_encoder(step)], -1)
        return self.grasp_pos_prompt_time_net(fused)

    def attend(
        self, query: torch.Tensor, context: SceneContext, with_weights: bool = False
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Cross-attention of ``query`` ``(B, G, D)`` over each scene's cached keys/values -> ``(B, G, D)``.

        ``with_weights`` also returns the attention weights ``(B, heads, G, n)`` (training's grounding loss).
        """
        B, G, D = query.shape
        attn = self.cross_attention
        w_q, b_q = attn.in_proj_weight[:D], attn.in_proj_bias[:D]
        q = F.linear(query, w_q, b_q).view(B, G, self.heads, D // self.heads).transpose(1, 2)
        if with_weights:
            weights = torch.softmax(q @ context.keys.transpose(-1, -2) / math.sqrt(D // self.heads), -1)
            out = weights @ context.values
        else:
            out = F.scaled_dot_product_attention(q, context.keys, context.values)
        out = attn.out_proj(out.transpose(1, 2).reshape(B, G, D))
        return (out, weights) if with_weights else out

    def predict_noise(
        self,
        g_t: torch.Tensor,
        step: torch.Tensor,
        text: torch.Tensor,
        context: SceneContext,
        text_mask: torch.Tensor | None = None,
        with_attention: bool = False,
        segment: torch.Tensor | None = None,
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Predicted noise ``(B, G, 7)`` for grasps ``g_t`` ``(B, G, 7)`` in ``context``'s ``B`` scenes.

        ``step`` ``(B, G)`` (or broadcastable) is the diffusion step t in 1..T; ``text`` ``(B, G, D)``
        (or ``(B, 1, D)``) the prompt embedding; ``text_mask`` (broadcastable to ``(B, G, 1)``,
        1 keep / 0 drop) multiplies it, as the reference drops the prompt. ``with_attention`` also
        returns the cross-attention weights ``(B, heads, G, n)``. ``segment`` ``(B, G, m)``: the
        segmentation logits of each query's text, when the caller computed them once for all steps
        (a segmenting network computes them from ``text`` otherwise).
        """
        step = self._steps(g_t, step, context)
        if text_mask is not None:
            text = text * text_mask
        q = self.query(g_t, step, text)
        if not (with_attention or self.anchor):
            return self.final_net(self.attend(q, context) + q)
        out, weights = self.attend(q, context, with_weights=True)
        eps = self.final_net(out + q)
        if self.anchor:
            if self.segment and segment is None:
                segment = self.segment_logits(context, text.expand(g_t.shape[0], g_t.shape[1], -1))
            eps = self.anchor_noise(eps, g_t, step, weights.mean(1), context, segment)
        return (eps, weights) if with_attention else eps

    def predict_parts(
        self, g_t: torch.Tensor, step: torch.Tensor, text: torch.Tensor, context: SceneContext
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The un-anchored noise ``(B, G, 7)`` and the head-averaged attention ``(B, G, n)``.

        For guidance that edits *where* to grasp before the anchor turns it into noise
        (:meth:`anchor_noise`); ``predict_noise`` is ``anchor_noise(*predict_parts(...))``.
        """
        step = self._steps(g_t, step, context)
        q = self.query(g_t, step, text)
        out, weights = self.attend(q, context, with_weights=True)
        return self.final_net(out + q), weights.mean(1)

    def _steps(self, g_t: torch.Tensor, step: torch.Tensor, context: SceneContext) -> torch.Tensor:
        if g_t.dim() != 3 or g_t.shape[0] != context.batch or g_t.shape[-1] != GRASP_DIM:
            raise InputError(f"grasps must be (B={context.batch}, G, 7), got {tuple(g_t.shape)}")
        return torch.as_tensor(step, device=g_t.device).expand(g_t.shape[:-1])

    def anchor_noise(self, eps: torch.Tensor, g_t: torch.Tensor, step: torch.Tensor, pi: torch.Tensor,
                     context: SceneContext, segment: torch.Tensor | None = None) -> torch.Tensor:
        """Add to the centre coordinates the posterior-mean noise of the prior that attention ``pi`` ``(B, G, n)`` puts on the tokens.

        With ``x = sqrt(ab) x0 + sqrt(1 - ab) e`` and ``v = ab s^2 + 1 - ab``, the posterior-mean noise
        is ``sqrt(1 - ab) (x - sqrt(ab) m) / v``: ``m = sum_k pi_k p_k`` for the ``"mean"`` prior, and
        for the ``"mixture"`` prior ``m = sum_k r_k p_k`` with responsibilities
        ``r_k ∝ pi_k exp(-|x - sqrt(ab) p_k|^2 / 2v)`` (the same ``v`` for every component).
        With ``segment`` (logits ``(B, G, m)``) the components are the fine centroids instead, weighted
        ``pi_parent / (centroids of that parent) * sigmoid(logit)`` (renormalised).
        """
        if self.alpha_bars is None:
            raise InputError("an anchored network needs its schedule: call set_schedule(schedule.alpha_bars)")
        if context.positions is None:
            raise InputError("an anchored network needs the tokens' positions (local descriptions)")
        step = torch.as_tensor(step, device=g_t.device).expand(g_t.shape[:-1])
        ab = self.alpha_bars[step.long()].unsqueeze(-1)  # (B, G, 1)
        var = ab * ANCHOR_SPREAD**2 + 1 - ab
        x = g_t[..., CENTRE]
        positions = context.positions
        if segment is not None:
            parent = context.fine_parent.unsqueeze(1).expand(-1, pi.shape[1], -1)  # (B, G, m)
            pi = torch.gather(pi, 2, parent) * context.fine_share.unsqueeze(1) * torch.sigmoid(segment)
            pi = pi / pi.sum(-1, keepdim=True).clamp_min(1e-12)
            positions = context.fine_positions
        if self.anchor == "mixture":
            # |x - sqrt(ab) p_k|^2 = |x|^2 - 2 sqrt(ab) x.p_k + ab |p_k|^2; |x|^2 is the same for every k and cancels
            # in the softmax, so one (G x 3) @ (3 x n) product replaces a (G, n, 3) tensor of offsets
            cross = x @ positions.transpose(1, 2)  # (B, G, n)
            square = positions.pow(2).sum(-1).unsqueeze(1)  # (B, 1, n)
            logits = torch.log(pi.clamp_min(1e-12)) - (ab * square - 2 * ab.sqrt() * cross) / (2 * var)
            anchor = torch.softmax(logits, -1) @ positions  # (B, G, 3)
        else:
            anchor = pi @ positions
        prior = (1 - ab).sqrt() * (x - ab.sqrt() * anchor) / var
        return torch.cat([eps[..., :3], eps[..., CENTRE] + prior, eps[..., 6:]], -1)


def anchor_mode(anchor: bool | str | None) -> str | None:
    """A checkpoint's ``anchor`` setting as a mode: ``true`` (older checkpoints) is ``"mean"``, false/None none."""
    if anchor is None or anchor is False:
        return None
    if anchor is True:
        return "mean"
    if anchor not in ANCHOR_MODES:
        raise InputError(f"unknown anchor {anchor!r} ({', '.join(ANCHOR_MODES)}, true or false)")
    return anchor
