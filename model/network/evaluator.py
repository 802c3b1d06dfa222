"""A learned grasp evaluator: P(grasp succeeds | scene, prompt, grasp), in the spirit of GraspGen's discriminator.

It ranks the detection pipeline's candidates at deployment, where no mask says which points are
the named object. It sees only what a robot has:

* the **local patch**: up to :data:`PATCH_POINTS` scene points in a box around the gripper,
  in the grasp frame (position, colour, whether inside the closing volume), through a shared
  MLP and a max-pool (PointNet);
* the **prompt**: the frozen text embedding the detector already computed;
* the **scene**: the detector's scene tokens, attended to by a query made from patch and prompt
  (so "the large mug" can be told from "the small mug");
* a few **grasp facts**: width, points between the fingers, points in the patch.

Trained (``model.training.evaluator_train``) on the generator's own samples on training scenes, labelled
by the exact checks and the object masks (``model.training.evaluator_data``). Its weights ride in the
checkpoint under ``"evaluator"``; :class:`GraspEvaluator` is what ``Detector.evaluator`` holds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from model.geometry.grasp import MAX_WIDTH
from model.geometry.gripper import CLOSING_HALF_Y, FINGER_TIP, HALF_SPAN, REFERENCE_WIDTH, STEM_TOP, slab_candidates

PATCH_POINTS = 48
PATCH_MARGIN_X = 0.02  # m beyond the finger's x
PATCH_HALF_Y = 0.03
PATCH_Z = (-0.02, FINGER_TIP + 0.02)
POINT_FEATURES = 7  # local xyz x10, rgb - 0.5, inside-closing-volume flag
EXTRA_FEATURES = 3  # width / max width, log1p(held points), log1p(patch points)
FORMAT = "lgrasp6d-evaluator/1"


@dataclass(frozen=True)
class EvaluatorConfig:
    dim: int = 128
    text_dim: int = 384
    heads: int = 4


def patches(points: np.ndarray, colours: np.ndarray, poses: np.ndarray, widths: np.ndarray,
            k: int = PATCH_POINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local patches ``(M, k, 7)``, their validity ``(M, k)`` bool and extras ``(M, 3)``, from the cloud only.

    The ``k`` points nearest the closing volume's centre inside the box around each gripper
    (deterministic), in the grasp frame.
    """
    points = np.asarray(points, np.float64)
    poses = np.asarray(poses, np.float64)
    widths = np.asarray(widths, np.float64)
    m = poses.shape[0]
    feats = np.zeros((m, k, POINT_FEATURES), np.float32)
    valid = np.zeros((m, k), bool)
    extras = np.zeros((m, EXTRA_FEATURES), np.float32)
    extras[:, 0] = widths / MAX_WIDTH
    if m == 0:
        return feats, valid, extras
    m_idx, p_idx, q = slab_candidates(points, poses, PATCH_HALF_Y)  # the gripper tests' pre-filter, a wider slab
    half_x = HALF_SPAN * widths[m_idx] / REFERENCE_WIDTH
    box = (np.abs(q[:, 0]) <= half_x + PATCH_MARGIN_X) & (q[:, 2] >= PATCH_Z[0]) & (q[:, 2] <= PATCH_Z[1])
    p_idx, m_idx, q, half_x = p_idx[box], m_idx[box], q[box], half_x[box]
    inside = (np.abs(q[:, 0]) < half_x) & (np.abs(q[:, 1]) < CLOSING_HALF_Y) & (q[:, 2] > STEM_TOP) & (q[:, 2] < FINGER_TIP)
    held = np.bincount(m_idx[inside], minlength=m)
    count = np.bincount(m_idx, minlength=m)
    extras[:, 1] = np.log1p(held)
    extras[:, 2] = np.log1p(count)
    centre_z = 0.5 * (STEM_TOP + FINGER_TIP)
    dist = q[:, 0] ** 2 + q[:, 1] ** 2 + (q[:, 2] - centre_z) ** 2
    order = np.lexsort((dist, m_idx))
    m_sorted = m_idx[order]
    starts = np.searchsorted(m_sorted, np.arange(m))
    rank = np.arange(len(order)) - starts[m_sorted]
    keep = rank < k
    sel = order[keep]
    mi, ri = m_sorted[keep], rank[keep]
    feats[mi, ri, 0:3] = q[sel] * 10.0
    feats[mi, ri, 3:6] = colours[p_idx[sel]] - 0.5
    feats[mi, ri, 6] = inside[sel]
    valid[mi, ri] = True
    return feats, valid, extras


class EvaluatorNet(nn.Module):
    """Patch PointNet + prompt + attention over the scene tokens -> one success logit per grasp."""

    def __init__(self, config: EvaluatorConfig = EvaluatorConfig()) -> None:
        super().__init__()
        d = config.dim
        self.config = config
        self.point_mlp = nn.Sequential(nn.Linear(POINT_FEATURES, 64), nn.ReLU(), nn.Linear(64, d), nn.ReLU(), nn.Linear(d, d))
        self.text_proj = nn.Sequential(nn.Linear(config.text_dim, d), nn.ReLU())
        self.extra_proj = nn.Sequential(nn.Linear(EXTRA_FEATURES, 32), nn.ReLU())
        self.query = nn.Linear(2 * d, d)
        self.attention = nn.MultiheadAttention(d, config.heads, kdim=config.text_dim, vdim=config.text_dim, batch_first=True)
        self.head = nn.Sequential(nn.Linear(4 * d + 32, d), nn.ReLU(), nn.Linear(d, d // 2), nn.ReLU(), nn.Linear(d // 2, 1))

    def forward(self, feats: torch.Tensor, valid: torch.Tensor, extras: torch.Tensor, text: torch.Tensor,
                tokens: torch.Tensor, scene_index: torch.Tensor | None = None) -> torch.Tensor:
        """``feats (B, k, 7)``, ``valid (B, k)``, ``extras (B, 3)``, ``text (B, D)`` -> logits ``(B,)``.

        ``tokens (S, n, D)``: the scene tokens, one row per scene; ``scene_index (B,)`` says which
        scene each grasp is in (None: ``S`` is 1 or ``B``). Keys and values are projected once per
        scene, not once per grasp (the projection is most of the cost).
        """
        h = self.point_mlp(feats)
        h = h.masked_fill(~valid[..., None], float("-inf")).amax(1)
        h = torch.where(torch.isfinite(h), h, torch.zeros_like(h))  # an empty patch pools to zero
        t = self.text_proj(text)
        q = self.query(torch.cat([h, t], -1))
        ctx = self._attend(q, tokens, scene_index)
        x = torch.cat([h, t, ctx, h * t, self.extra_proj(extras)], -1)
        return self.head(x)[:, 0]

    def _attend(self, q: torch.Tensor, tokens: torch.Tensor, scene_index: torch.Tensor | None) -> torch.Tensor:
        """``self.attention(q, tokens, tokens)`` with the key/value projections made once per scene."""
        att = self.attention
        d, heads = q.shape[-1], att.num_heads
        bq, bk, bv = att.in_proj_bias.chunk(3)
        qh = (q @ att.q_proj_weight.T + bq).reshape(-1, heads, 1, d // heads)
        k = (tokens @ att.k_proj_weight.T + bk).reshape(tokens.shape[0], -1, heads, d // heads).transpose(1, 2)
        v = (tokens @ att.v_proj_weight.T + bv).reshape(tokens.shape[0], -1, heads, d // heads).transpose(1, 2)
        if scene_index is not None:
            k, v = k[scene_index], v[scene_index]
        elif k.shape[0] == 1:
            k, v = k.expand(qh.shape[0], -1, -1, -1), v.expand(qh.shape[0], -1, -1, -1)
        out = torch.nn.functional.scaled_dot_product_attention(qh, k, v)  # (B, heads, 1, d/heads)
        return att.out_proj(out.reshape(-1, d))


class GraspEvaluator:
    """A trained :class:`EvaluatorNet` and its name, ready to score a detection's candidates."""

    def __init__(self, net: EvaluatorNet, name: str, metrics: dict[str, Any] | None = None) -> None:
        self.net = net.eval()
        self.name = name
        self.metrics = dict(metrics or {})

    @torch.inference_mode()
    def predict(self, context, text: torch.Tensor, points: np.ndarray, colours: np.ndarray, poses: np.ndarray,
                widths: np.ndarray) -> np.ndarray:
        """P(success) ``(M,)`` for grasps ``poses``/``widths`` on a scene (``context`` from the detector)."""
        if len(widths) == 0:
            return np.zeros(0)
        feats, valid, extras = patches(points, np.asarray(colours, np.float64), poses, widths)
        device = next(self.net.parameters()).device
        m = len(widths)
        tokens = context.tokens[:1].to(device, torch.float32)
        logits = self.net(torch.from_numpy(feats).to(device), torch.from_numpy(valid).to(device),
                          torch.from_numpy(extras).to(device), text.to(device, torch.float32).reshape(1, -1).expand(m, -1), tokens)
        return torch.sigmoid(logits).double().cpu().numpy()

    def to_payload(self) -> dict[str, Any]:
        """What a checkpoint stores under ``"evaluator"`` (plain containers and tensors)."""
        return {"format": FORMAT, "name": self.name, "config": asdict(self.net.config),
                "state": {k: v.detach().cpu() for k, v in self.net.state_dict().items()}, "metrics": dict(self.metrics)}

    @classmethod
    def from_payload(cls, payload: dict[str, Any]) -> GraspEvaluator:
        """Rebuild from :meth:`to_payload`'s dict; ValueError when it does not fit."""
        if not isinstance(payload, dict) or payload.get("format") != FORMAT:
            raise ValueError(f"evaluator format {payload.get('format') if isinstance(payload, dict) else None!r}, expected {FORMAT!r}")
        net = EvaluatorNet(EvaluatorConfig(**payload["config"]))
        net.load_state_dict(payload["state"], strict=True)
        return cls(net, str(payload["name"]), payload.get("metrics"))
