"""PointNet++ (multi-scale grouping) scene encoder: 8192 points xyz+rgb -> 128 scene tokens.

The layers, their names and shapes are those of the reference LGrasp6D encoder
(``../shared/notes/reference-state-dict.txt``), so a converted checkpoint loads one to one:
``sa{1,2,3}.conv_blocks.{scale}.{layer}`` (1x1 Conv2d) and ``sa{1,2,3}.bn_blocks.{scale}.{layer}``
(BatchNorm2d). The arithmetic is the reference's, reorganised to be fast on a CPU:

* Ball query returns exactly the reference's neighbours (the first ``k`` points within the radius
  in index order, padded with the first one) without sorting all N points per centroid: on a CPU
  it scans the points in blocks and stops for centroids that are full, on CUDA it uses a cumulative
  count plus a binary search (:func:`ball_query`).
* The first 1x1 convolution of each scale is linear in ``[features_j, xyz_j - centroid]``, so it is
  applied once per *source point* and once per centroid, then gathered, instead of once per
  (centroid, neighbour) pair. The result is the same tensor the reference convolves.
* Everything runs channels-last as matrix products; in eval mode BatchNorm is folded into the
  preceding weights. In train mode BatchNorm uses batch statistics and updates its running
  statistics exactly as ``nn.BatchNorm2d`` does on the reference's ``(B, C, K, S)`` tensor.

The grouped feature of a neighbour is its input features followed by its offset from the
centroid (the order of the reference's PointNet++ code, ``cat([features, offset])``); the input
features of ``sa1`` are all six input channels (xyz, rgb).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from model.errors import InputError
from model.geometry.grasp import TRANSLATION_SCALE

# (centroids, radii, neighbours, MLP widths per scale): the reference's three layers
SA1 = (2048, (0.05, 0.1, 0.2), (32, 64, 128), ((16, 16, 32), (32, 32, 64), (32, 48, 64)))
SA2 = (512, (0.2, 0.4), (64, 128), ((64, 64, 128), (64, 96, 128)))
SA3 = (128, (0.4, 0.8), (128, 256), ((128, 128, 256), (128, 196, 256)))
ENCODER_CHANNELS = 512  # sa3 output: 256 + 256
LOCAL_CHANNELS = 160 + 256 + 3 + 3  # sa1 and sa2 features, rgb and position at each sa3 centroid
IN_FEATURES = 6  # xyz + rgb
_CHUNK_ELEMENTS = 1 << 19  # eval-mode MLP rows per chunk x widest layer: ~2 MiB of activations
_MIN_CHUNK_ROWS = 8192  # below this the matrix products lose more than the cache gains


def farthest_point_sample(
    xyz: torch.Tensor,
    n: int,
    *,
    generator: torch.Generator | None = None,
    start: int | None = None,
) -> torch.Tensor:
    """Indices ``(B, n)`` of ``n`` farthest points of ``xyz`` ``(B, N, 3)``.

    Like the reference, the first point is drawn at random (from ``generator`` when given, so a
    seeded generator gives the same samples); ``start`` fixes it instead. Each of the ``n``
    iterations is one vectorised update over all points of all batch elements.
    """
    B, N, _ = xyz.shape
    if not 0 < n <= N:
        raise InputError(f"cannot sample {n} of {N} points")
    if start is None:
        device = generator.device if generator is not None else xyz.device
        far = torch.randint(0, N, (B, 1), generator=generator, device=device).to(xyz.device)
    else:
        if not 0 <= start < N:
            raise InputError(f"FPS start index {start} outside 0..{N - 1}")
        far = torch.full((B, 1), start, dtype=torch.long, device=xyz.device)
    if xyz.device.type == "cpu":
        return _fps_numpy(xyz, n, far.squeeze(1))
    return _fps_torch(xyz, n, far)


def _fps_torch(xyz: torch.Tensor, n: int, far: torch.Tensor) -> torch.Tensor:
    """FPS as torch ops (any device): per iteration one gather, one distance update, one argmax."""
    B, N, _ = xyz.shape
    planes = xyz.detach().transpose(1, 2).contiguous()  # (B, 3, N)
    dist = torch.full((B, N), float("inf"), dtype=xyz.dtype, device=xyz.device)
    diff = torch.empty_like(planes)
    picked = []
    for _ in range(n):
        picked.append(far)
        centre = torch.gather(planes, 2, far.unsqueeze(1).expand(B, 3, 1))
        torch.sub(planes, centre, out=diff)
        diff.square_()
        torch.minimum(dist, diff.sum(1), out=dist)
        far = dist.argmax(-1, keepdim=True)
    return torch.cat(picked, 1)


def _fps_numpy(xyz: torch.Tensor, n: int, start: torch.Tensor) -> torch.Tensor:
    """FPS on the CPU through numpy: the same float32 arithmetic as :func:`_fps_torch` with a
    third of its per-iteration dispatch cost (the loop is latency-bound: 8192 points a step)."""
    B, N, _ = xyz.shape
    planes = np.ascontiguousarray(xyz.detach().numpy().transpose(2, 0, 1), dtype=np.float32)  # (3, B, N)
    px, py, pz = planes
    dist = np.full((B, N), np.inf, np.float32)
    d, tmp = np.empty_like(dist), np.empty_like(dist)
    far = start.numpy().astype(np.int64)
    rows = np.arange(B)
    picked = np.empty((B, n), np.int64)
    for i in range(n):
        picked[:, i] = far
        centre = planes[:, rows, far][:, :, None]  # (3, B, 1)
        np.subtract(px, centre[0], out=d)
        np.multiply(d, d, out=d)
        np.subtract(py, centre[1], out=tmp)
        np.multiply(tmp, tmp, out=tmp)
        d += tmp
        np.subtract(pz, centre[2], out=tmp)
        np.multiply(tmp, tmp, out=tmp)
        d += tmp
        np.minimum(dist, d, out=dist)
        far = dist.argmax(1)
    return torch.from_numpy(picked)


def _square_distance(centres: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """``|c|^2 + |p|^2 - 2 c.p`` for ``(R, 3)`` x ``(C, 3)`` -> ``(R, C)`` (the reference's formula)."""
    out = torch.addmm(points.square().sum(-1).unsqueeze(0), centres, points.t(), alpha=-2)
    return out.add_(centres.square().sum(-1, keepdim=True))


def _first_k(inside: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Positions of the first ``k`` True per row of ``inside`` ``(R, C)`` (``C`` where there are
    fewer) and the number of True per row: a running count searched for 1..k, no sort."""
    # int16 counts are ~15 % faster on a CPU and exact for rows shorter than 32767
    dtype = torch.int16 if inside.device.type == "cpu" and inside.shape[1] < 32767 else torch.int32
    rank = inside.cumsum(-1, dtype=dtype)
    targets = torch.arange(1, k + 1, dtype=dtype, device=inside.device).expand(inside.shape[0], k)
    return torch.searchsorted(rank, targets.contiguous()), rank[:, -1]


def _ball_query_dense(xyz: torch.Tensor, centres: torch.Tensor, radii, ks) -> list[torch.Tensor]:
    """All pairs at once (one kernel each: best on a GPU)."""
    N = xyz.shape[0]
    d2 = _square_distance(centres, xyz)
    return [_first_k(d2 <= r * r, k)[0].clamp_(max=N) for r, k in zip(radii, ks)]


def _ball_query_blocked(xyz: torch.Tensor, centres: torch.Tensor, radii, ks, block: int) -> list[torch.Tensor]:
    """Scan the points in index blocks, dropping centroids once all their scales are full.

    The result is the same as the dense version; it only looks at as many points as it needs
    (with randomly ordered points, ~k / density of them instead of all N).
    """
    N, S = xyz.shape[0], centres.shape[0]
    device = xyz.device
    outs = [torch.full((S, k), N, dtype=torch.long, device=device) for k in ks]
    counts = [torch.zeros(S, dtype=torch.long, device=device) for _ in ks]
    active = torch.arange(S, device=device)
    for start in range(0, N, block):
        d2 = _square_distance(centres[active], xyz[start : start + block])
        still = torch.zeros(active.shape[0], dtype=torch.bool, device=device)
        for r, k, out, count in zip(radii, ks, outs, counts):
            need = count[active] < k
            n_need = int(need.sum())
            if n_need == 0:
                continue
            rows, d2_rows = active, d2
            if n_need < need.shape[0]:  # only the centroids still short of k at this radius
                sub = need.nonzero().squeeze(1)
                rows, d2_rows = active[sub], d2.index_select(0, sub)
            have = count[rows]
            pos, found = _first_k(d2_rows <= r * r, k)  # (R, k) local positions, block size where absent
            slot = have.unsqueeze(1) + torch.arange(k, device=device)  # where the j-th hit of this block goes
            ok = (slot < k) & (pos < d2.shape[1])
            out[rows.unsqueeze(1).expand_as(slot)[ok], slot[ok]] = pos[ok] + start
            total = (have + found).clamp_(max=k)
            count[rows] = total
            if n_need < need.shape[0]:
                still[sub] |= total < k
            else:
                still |= total < k
        active = active[still]
        if active.numel() == 0:
            break
    return outs


def ball_query(
    xyz: torch.Tensor,
    centres: torch.Tensor,
    radii: float | tuple[float, ...],
    ks: int | tuple[int, ...],
    *,
    block: int = 1024,
) -> list[torch.Tensor]:
    """Neighbour indices ``(B, S, k)`` per radius: the reference's ball query, without its sort.

    For each centroid, the first ``k`` points (in index order) whose squared distance is at most
    ``r^2``, padded with the first of them, exactly as the reference's sort-based query returns.
    Several radii share one distance computation. ``xyz`` is ``(B, N, 3)``, ``centres`` ``(B, S, 3)``.
    """
    radii = (radii,) if isinstance(radii, (int, float)) else tuple(radii)
    ks = (ks,) if isinstance(ks, int) else tuple(ks)
    B, N, _ = xyz.shape
    per_batch = []
    for b in range(B):
        if xyz.is_cuda:
            per_batch.append(_ball_query_dense(xyz[b], centres[b], radii, ks))
        else:
            per_batch.append(_ball_query_blocked(xyz[b], centres[b], radii, ks, block))
    result = []
    for i in range(len(radii)):
        idx = torch.stack([p[i] for p in per_batch])  # (B, S, k)
        first = idx[..., :1].expand_as(idx)
        result.append(torch.where(idx >= N, first, idx))
    return result


def _gather_rows(values: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``values`` ``(B, N, C)`` at ``idx`` ``(B, S, K)`` -> ``(B * S * K, C)``."""
    B, N, C = values.shape
    offset = (torch.arange(B, device=idx.device) * N).view(B, 1, 1)
    return values.reshape(B * N, C).index_select(0, (idx + offset).reshape(-1))


def _batch_norm(h: torch.Tensor, bn: nn.BatchNorm2d) -> torch.Tensor:
    """``bn`` applied to channels-last rows ``(M, C)``, updating its statistics as BatchNorm2d does."""
    momentum = 0.0 if bn.momentum is None else bn.momentum
    if bn.training and bn.track_running_stats:
        bn.num_batches_tracked.add_(1)
        if bn.momentum is None:
            momentum = 1.0 / float(bn.num_batches_tracked)
    use_batch = bn.training or bn.running_mean is None
    return F.batch_norm(h, bn.running_mean, bn.running_var, bn.weight, bn.bias, use_batch, momentum, bn.eps)


def _folded(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """Eval-mode conv+BN as one affine map ``(W (out, in), b (out,))``."""
    scale = bn.weight * torch.rsqrt(bn.running_var + bn.eps)
    w = conv.weight.flatten(1) * scale.unsqueeze(1)
    b = (conv.bias - bn.running_mean) * scale + bn.bias
    return w, b


class SetAbstractionMSG(nn.Module):
    """One multi-scale set-abstraction layer: FPS centroids, ball-query groups, shared MLP, max."""

    def __init__(self, npoint: int, radii, nsamples, in_channels: int, mlps) -> None:
        super().__init__()
        self.npoint = npoint
        self.radii = tuple(radii)
        self.nsamples = tuple(nsamples)
        self.in_channels = in_channels  # features per point, without the 3 offset channels
        self.conv_blocks = nn.ModuleList()
        self.bn_blocks = nn.ModuleList()
        for widths in mlps:
            convs, bns = nn.ModuleList(), nn.ModuleList()
            last = in_channels + 3
            for width in widths:
                convs.append(nn.Conv2d(last, width, 1))
                bns.append(nn.BatchNorm2d(width))
                last = width
            self.conv_blocks.append(convs)
            self.bn_blocks.append(bns)
        self.out_channels = sum(widths[-1] for widths in mlps)

    def _layers(self, scale: int) -> list[tuple[torch.Tensor, torch.Tensor, nn.BatchNorm2d | None]]:
        """Per layer ``(W, b, bn)``: raw weights and the BN to apply in training, BN folded in eval."""
        layers = []
        for conv, bn in zip(self.conv_blocks[scale], self.bn_blocks[scale]):
            if bn.training:
                layers.append((conv.weight.flatten(1), conv.bias, bn))
            else:
                layers.append((*_folded(conv, bn), None))
        return layers

    @staticmethod
    def _group_mlp(layers, per_point: torch.Tensor, per_centre: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """Gather the first layer's pre-activations, run the rest of the MLP, max over neighbours."""
        B, S, K = idx.shape
        h = _gather_rows(per_point, idx).view(B, S, K, -1).sub_(per_centre.unsqueeze(2)).view(B * S * K, -1)
        for i, (w, b, bn) in enumerate(layers):
            if i > 0:
                h = F.linear(h, w, b)
            if bn is not None:
                h = _batch_norm(h, bn)
            h = torch.relu_(h)
        return h.view(B, S, K, -1).amax(2)

    def _chunk(self, scale: int, k: int) -> int:
        """Centroids per eval chunk: ~_CHUNK_ELEMENTS activations, at least _MIN_CHUNK_ROWS rows."""
        widest = max(conv.out_channels for conv in self.conv_blocks[scale])
        rows = max(_MIN_CHUNK_ROWS, _CHUNK_ELEMENTS // widest)
        return max(1, rows // k)

    def forward(
        self,
        xyz: torch.Tensor,
        features: torch.Tensor,
        *,
        generator: torch.Generator | None = None,
        fps_start: int | None = None,
        return_index: bool = False,
    ) -> tuple[torch.Tensor, ...]:
        """``xyz`` ``(B, N, 3)``, ``features`` ``(B, N, C)`` -> centroids ``(B, S, 3)``, ``(B, S, C')``.

        ``return_index`` adds the centroids' indices ``(B, S)`` into ``xyz`` as a third element.
        """
        B = xyz.shape[0]
        centre_idx = farthest_point_sample(xyz, self.npoint, generator=generator, start=fps_start)
        centres = torch.gather(xyz, 1, centre_idx.unsqueeze(-1).expand(B, self.npoint, 3))
        out = self.abstract(xyz, features, centres)
        if return_index:
            return centres, out, centre_idx
        return centres, out

    def abstract(self, xyz: torch.Tensor, features: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
        """The features ``(B, S, C')`` of given centroids ``(B, S, 3)``: group their neighbours, MLP, max.

        A centroid's feature depends only on its own neighbourhood, so any subset of the FPS
        centroids gets exactly the features the full set would (what cheap encoder training uses).
        """
        S = centres.shape[1]
        groups = ball_query(xyz.detach(), centres.detach(), self.radii, self.nsamples)
        C = self.in_channels
        outputs = []
        for scale, idx in enumerate(groups):
            layers = self._layers(scale)
            w, b, _ = layers[0]
            # first layer on [f_j, x_j - c] = (W_f f_j + W_x x_j) - W_x c: once per point, once per centroid
            per_point = F.linear(features, w[:, :C]) + F.linear(xyz, w[:, C:])
            per_centre = F.linear(centres, w[:, C:], -b)
            step = S if self.training else self._chunk(scale, idx.shape[-1])
            # eval: centroid chunks keep the narrow, tall intermediates of sa1/sa2 in cache (train: one
            # chunk, BatchNorm needs the statistics of all rows)
            chunks = [
                self._group_mlp(layers, per_point, per_centre[:, s : s + step], idx[:, s : s + step])
                for s in range(0, S, step)
            ]
            outputs.append(chunks[0] if len(chunks) == 1 else torch.cat(chunks, 1))
        return torch.cat(outputs, -1)


class PointNet2Encoder(nn.Module):
    """Scene points ``(B, N, 6)`` (xyz in metres, rgb in [0, 1]) -> tokens ``(B, 128, out_dim)``.

    ``sa1``/``sa2``/``sa3`` are the reference's layers (512 channels out). ``proj`` maps them to the
    text width when it is not 512 (MiniLM: 384); with CLIP (512) there is none, as in the reference.
    """

    def __init__(self, out_dim: int = ENCODER_CHANNELS) -> None:
        super().__init__()
        n1, r1, k1, m1 = SA1
        n2, r2, k2, m2 = SA2
        n3, r3, k3, m3 = SA3
        self.sa1 = SetAbstractionMSG(n1, r1, k1, IN_FEATURES, m1)
        self.sa2 = SetAbstractionMSG(n2, r2, k2, self.sa1.out_channels, m2)
        self.sa3 = SetAbstractionMSG(n3, r3, k3, self.sa2.out_channels, m3)
        self.out_dim = out_dim
        self.proj = nn.Identity() if out_dim == ENCODER_CHANNELS else nn.Linear(ENCODER_CHANNELS, out_dim)
        self.num_tokens = n3

    def forward(
        self,
        points: torch.Tensor,
        *,
        generator: torch.Generator | None = None,
        fps_start: int | None = None,
        with_local: bool = False,
        with_fine: bool = False,
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Encode ``points`` ``(B, N, 6)``; ``generator``/``fps_start`` make farthest-point sampling repeatable.

        ``with_local`` also returns each token's local description ``(B, 128, LOCAL_CHANNELS)``: the
        ``sa1`` and ``sa2`` features at its centroid (radii 5-40 cm, where ``sa3`` pools 40-80 cm,
        about a whole tabletop), the centroid's colour and its position ``5 (c - mean(xyz))``.
        ``sa3`` alone says little about *where* a token is or what small object it lies on.
        ``with_fine`` appends the same description of the 512 ``sa2`` centroids (about 15 an object)
        as rows 128..639 of ``local``: the fine point set a segmentation head labels.
        """
        if points.dim() != 3 or points.shape[-1] != IN_FEATURES:
            raise InputError(f"scene points must be (B, N, 6) xyz+rgb, got {tuple(points.shape)}")
        if points.shape[1] < SA1[0]:
            raise InputError(f"a scene needs at least {SA1[0]} points, got {points.shape[1]}")
        points = points.to(self.sa1.conv_blocks[0][0].weight.dtype)  # dataset clouds are float64
        xyz = points[..., :3].contiguous()
        xyz1, f1, i1 = self.sa1(xyz, points, generator=generator, fps_start=fps_start, return_index=True)
        xyz2, f2, i2 = self.sa2(xyz1, f1, generator=generator, fps_start=fps_start, return_index=True)
        xyz3, f3, i3 = self.sa3(xyz2, f2, generator=generator, fps_start=fps_start, return_index=True)
        tokens = self.proj(f3)
        if not with_local:
            return tokens
        in1 = torch.gather(i2, 1, i3)  # sa3 centroids as sa1 centroids
        in0 = torch.gather(i1, 1, in1)  # ... and as input points
        local = torch.cat([
            _take(f1, in1), _take(f2, i3), _take(points[..., 3:], in0),
            TRANSLATION_SCALE * (xyz3 - xyz.mean(1, keepdim=True)),
        ], -1)
        if with_fine:
            fine = torch.cat([
                _take(f1, i2), f2, _take(points[..., 3:], torch.gather(i1, 1, i2)),
                TRANSLATION_SCALE * (xyz2 - xyz.mean(1, keepdim=True)),
            ], -1)
            local = torch.cat([local, fine], 1)
        return tokens, local


def _take(values: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``values`` ``(B, N, C)`` at ``idx`` ``(B, S)`` -> ``(B, S, C)``."""
    return torch.gather(values, 1, idx.unsqueeze(-1).expand(-1, -1, values.shape[-1]))
