"""The reference implementation's way of computing the same network, kept as an executable spec.

These functions reproduce how the public LGrasp6D code evaluates our modules: farthest-point
sampling with a masked update, ball query by a full sort over all N points per centroid,
grouped tensors convolved in ``(B, C, K, S)`` layout, and cross-attention through
``nn.MultiheadAttention`` with the scene tokens projected to keys/values on every call. They are
slow on purpose: the tests check the fast paths against them and the benchmark times them as the
baseline. Nothing in the product calls them.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from model.network.pointnet2 import PointNet2Encoder, SetAbstractionMSG


def fps_reference(xyz: torch.Tensor, n: int, start: torch.Tensor) -> torch.Tensor:
    """The reference's farthest-point sampling loop; ``start`` ``(B,)`` is the first index."""
    B, N, _ = xyz.shape
    centroids = torch.zeros(B, n, dtype=torch.long, device=xyz.device)
    distance = torch.ones(B, N, dtype=xyz.dtype, device=xyz.device) * 1e10
    farthest = start.clone()
    batch = torch.arange(B, device=xyz.device)
    for i in range(n):
        centroids[:, i] = farthest
        centroid = xyz[batch, farthest, :].view(B, 1, 3)
        dist = torch.sum((xyz - centroid) ** 2, -1)
        mask = dist < distance
        distance[mask] = dist[mask]
        farthest = torch.max(distance, -1)[1]
    return centroids


def square_distance_reference(src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
    """``(B, S, 3)`` x ``(B, N, 3)`` -> ``(B, S, N)`` squared distances, the reference's expansion."""
    d = -2 * torch.matmul(src, dst.permute(0, 2, 1))
    d += torch.sum(src**2, -1).unsqueeze(-1)
    d += torch.sum(dst**2, -1).unsqueeze(1)
    return d


def ball_query_reference(radius: float, k: int, xyz: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """The reference's ball query: mark points outside as N, sort all N per centroid, keep k."""
    B, N, _ = xyz.shape
    S = centres.shape[1]
    idx = torch.arange(N, dtype=torch.long, device=xyz.device).view(1, 1, N).repeat(B, S, 1)
    idx[square_distance_reference(centres, xyz) > radius**2] = N
    idx = idx.sort(dim=-1)[0][:, :, :k]
    first = idx[:, :, 0].view(B, S, 1).repeat(1, 1, k)
    mask = idx == N
    idx[mask] = first[mask]
    return idx


def _index_points(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    B = points.shape[0]
    view = [B] + [1] * (idx.dim() - 1)
    batch = torch.arange(B, device=points.device).view(view).expand_as(idx)
    return points[batch, idx]


def set_abstraction_reference(
    sa: SetAbstractionMSG, xyz: torch.Tensor, features: torch.Tensor, start: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``sa`` evaluated as the reference does (``(B, C, K, S)`` convolutions, sort-based grouping)."""
    B, _, C = xyz.shape
    S = sa.npoint
    centres = _index_points(xyz, fps_reference(xyz, S, start))
    outputs = []
    for scale, (radius, k) in enumerate(zip(sa.radii, sa.nsamples)):
        idx = ball_query_reference(radius, k, xyz, centres)
        grouped_xyz = _index_points(xyz, idx) - centres.view(B, S, 1, C)
        grouped = torch.cat([_index_points(features, idx), grouped_xyz], dim=-1).permute(0, 3, 2, 1)
        for conv, bn in zip(sa.conv_blocks[scale], sa.bn_blocks[scale]):
            grouped = F.relu(bn(conv(grouped)))
        outputs.append(torch.max(grouped, 2)[0])
    return centres, torch.cat(outputs, dim=1).permute(0, 2, 1)


def encode_reference(encoder: PointNet2Encoder, points: torch.Tensor, start: int = 0) -> torch.Tensor:
    """Tokens ``(B, 128, D)`` computed the reference's way; every FPS starts at index ``start``."""
    B = points.shape[0]
    first = torch.full((B,), start, dtype=torch.long, device=points.device)
    xyz = points[..., :3].contiguous()
    xyz1, f1 = set_abstraction_reference(encoder.sa1, xyz, points, first)
    xyz2, f2 = set_abstraction_reference(encoder.sa2, xyz1, f1, first)
    _, f3 = set_abstraction_reference(encoder.sa3, xyz2, f2, first)
    return encoder.proj(f3)


def predict_noise_reference(
    net, g: torch.Tensor, t: torch.Tensor, text: torch.Tensor, tokens: torch.Tensor
) -> torch.Tensor:
    """The reference's ``forward_precomputing``: one query per row, keys/values from ``tokens`` ``(M, n, D)``."""
    q = net.grasp_pos_prompt_time_net(torch.cat([net.grasp_encoder(g) + text, net.time_encoder(t)], dim=1))
    q = q.unsqueeze(1)
    e, _ = net.cross_attention(query=q, key=tokens, value=tokens)
    return net.final_net(e.squeeze(1) + q.squeeze(1))
