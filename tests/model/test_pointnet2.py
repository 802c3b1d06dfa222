"""PointNet++ encoder: FPS and ball query against brute force, the fast MLP against the reference's
way of computing it, shapes, parameter names, determinism."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import torch

from model.errors import InputError
from model.network.pointnet2 import (
    PointNet2Encoder,
    _ball_query_blocked,
    _ball_query_dense,
    _fps_torch,
    ball_query,
    farthest_point_sample,
)
from model.network.reference_ops import ball_query_reference, encode_reference

NOTES = Path(__file__).resolve().parents[3] / "shared" / "notes" / "reference-state-dict.txt"


def brute_fps(xyz: np.ndarray, n: int, start: int) -> list[int]:
    """Textbook FPS in float64, one point at a time."""
    picked = [start]
    dist = np.full(len(xyz), np.inf)
    for _ in range(n - 1):
        dist = np.minimum(dist, ((xyz - xyz[picked[-1]]) ** 2).sum(1))
        picked.append(int(dist.argmax()))
    return picked


def brute_ball(xyz: np.ndarray, centre: np.ndarray, r: float, k: int) -> list[int]:
    """First k indices within r (index order), padded with the first."""
    inside = [i for i in range(len(xyz)) if ((xyz[i] - centre) ** 2).sum() <= r * r][:k]
    return inside + [inside[0]] * (k - len(inside))


def dyadic_cloud(rng: np.random.Generator, B: int, N: int) -> torch.Tensor:
    """Points on a 1/16 grid: every squared distance is exact in float32, so no boundary ties."""
    return torch.from_numpy(rng.integers(0, 12, size=(B, N, 3)) / 16.0).float()


def scene(rng: np.random.Generator, B: int = 1, N: int = 8192) -> torch.Tensor:
    xyz = rng.uniform([-0.3, -0.3, 0.4], [0.3, 0.3, 0.7], size=(B, N, 3))
    return torch.from_numpy(np.concatenate([xyz, rng.uniform(0, 1, (B, N, 3))], -1)).float()


@pytest.mark.parametrize("impl", ["numpy", "torch"])
def test_fps_matches_brute_force(impl):
    rng = np.random.default_rng(0)
    xyz = torch.from_numpy(rng.normal(size=(3, 300, 3))).float()
    starts = [0, 17, 299]
    if impl == "numpy":
        got = torch.cat([farthest_point_sample(xyz[b : b + 1], 60, start=s) for b, s in enumerate(starts)])
    else:
        got = _fps_torch(xyz, 60, torch.tensor(starts).view(3, 1))
    for b, s in enumerate(starts):
        assert got[b].tolist() == brute_fps(xyz[b].double().numpy(), 60, s)


def test_fps_seeded_start_is_repeatable():
    xyz = torch.rand(2, 500, 3)
    a = farthest_point_sample(xyz, 20, generator=torch.Generator().manual_seed(3))
    b = farthest_point_sample(xyz, 20, generator=torch.Generator().manual_seed(3))
    c = farthest_point_sample(xyz, 20, generator=torch.Generator().manual_seed(4))
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert all(len(set(row.tolist())) == 20 for row in a)
    with pytest.raises(InputError):
        farthest_point_sample(xyz, 501)
    with pytest.raises(InputError):
        farthest_point_sample(xyz, 5, start=500)


@pytest.mark.parametrize("path", ["blocked", "dense", "public"])
def test_ball_query_matches_brute_force(path):
    rng = np.random.default_rng(1)
    xyz = dyadic_cloud(rng, 2, 400)
    centres = xyz[:, rng.choice(400, 40, replace=False)]
    radii, ks = (0.09, 0.2, 0.33), (4, 16, 40)  # r^2 never equals a multiple of 1/256
    if path == "public":
        got = ball_query(xyz, centres, radii, ks, block=64)
    else:
        fn = (lambda x, c: _ball_query_blocked(x, c, radii, ks, 64)) if path == "blocked" else (
            lambda x, c: _ball_query_dense(x, c, radii, ks)
        )
        raw = [fn(xyz[b], centres[b]) for b in range(2)]
        got = []
        for i in range(3):
            idx = torch.stack([r[i] for r in raw])
            got.append(torch.where(idx >= 400, idx[..., :1].expand_as(idx), idx))
    padded = 0
    for i, (r, k) in enumerate(zip(radii, ks)):
        for b in range(2):
            for s in range(40):
                want = brute_ball(xyz[b].numpy(), centres[b, s].numpy(), r, k)
                assert got[i][b, s].tolist() == want
                padded += want[-1] == want[0] and len(set(want)) < k
    assert padded > 0  # some centroids had fewer than k neighbours: the padding was exercised


def test_ball_query_equals_reference_sort_on_a_scene():
    rng = np.random.default_rng(2)
    xyz = dyadic_cloud(rng, 1, 4096)
    centres = xyz[:, farthest_point_sample(xyz, 512, start=0)[0]]
    ours = ball_query(xyz, centres, (0.1, 0.2), (32, 128))
    for got, (r, k) in zip(ours, [(0.1, 32), (0.2, 128)]):
        assert torch.equal(got, ball_query_reference(r, k, xyz, centres))


def _randomise_batchnorm(module: torch.nn.Module, seed: int) -> None:
    g = torch.Generator().manual_seed(seed)
    for m in module.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.copy_(torch.rand(m.num_features, generator=g) * 0.2 - 0.1)
            m.running_var.copy_(torch.rand(m.num_features, generator=g) + 0.5)
            m.weight.data.copy_(torch.rand(m.num_features, generator=g) + 0.5)
            m.bias.data.copy_(torch.rand(m.num_features, generator=g) * 0.2 - 0.1)


def test_encoder_eval_equals_reference_computation():
    torch.manual_seed(0)
    enc = PointNet2Encoder(384)
    _randomise_batchnorm(enc, 0)
    enc.eval()
    pts = scene(np.random.default_rng(3), N=4096)
    with torch.no_grad():
        fast = enc(pts, fps_start=0)
        ref = encode_reference(enc, pts, start=0)
    assert fast.shape == (1, 128, 384)
    torch.testing.assert_close(fast, ref, atol=2e-5, rtol=1e-4)


def test_encoder_train_mode_matches_reference_and_updates_bn_alike():
    torch.manual_seed(1)
    fast_enc = PointNet2Encoder(512)
    ref_enc = copy.deepcopy(fast_enc)
    fast_enc.train()
    ref_enc.train()
    pts = scene(np.random.default_rng(4), N=4096)
    fast = fast_enc(pts, fps_start=5)
    ref = encode_reference(ref_enc, pts, start=5)
    torch.testing.assert_close(fast, ref, atol=1e-3, rtol=1e-3)  # batch statistics: float32 sum order
    for (name, a), (_, b) in zip(fast_enc.named_buffers(), ref_enc.named_buffers()):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-4, msg=name)
    fast.square().mean().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in fast_enc.parameters())
    assert fast_enc.sa1.conv_blocks[0][0].weight.grad.abs().sum() > 0


def test_same_seed_same_tokens_and_batching():
    enc = PointNet2Encoder(384).eval()
    pts = scene(np.random.default_rng(5), B=2)
    with torch.no_grad():
        a = enc(pts[:1], generator=torch.Generator().manual_seed(7))
        b = enc(pts[:1], generator=torch.Generator().manual_seed(7))
        c = enc(pts[:1], generator=torch.Generator().manual_seed(8))
        one = enc(pts[1:].double(), fps_start=11)  # float64 as read from a dataset
        both = enc(pts, fps_start=11)
    assert torch.equal(a, b) and not torch.equal(a, c)
    torch.testing.assert_close(both[1:], one, atol=1e-5, rtol=1e-5)
    with pytest.raises(InputError):
        enc(pts[..., :3])
    with pytest.raises(InputError):
        enc(pts[:, :1000])


@pytest.mark.skipif(not NOTES.is_file(), reason=f"{NOTES} not present")
def test_parameter_names_and_shapes_are_the_references():
    want = {}
    for line in NOTES.read_text().splitlines():
        parts = line.split("\t")
        if len(parts) == 3 and parts[0].startswith("noise_predictor.scene_encoder."):
            want[parts[0].removeprefix("noise_predictor.scene_encoder.")] = tuple(
                int(x) for x in parts[1].strip("()").split(",") if x.strip()
            )
    assert len(want) > 100
    got = {k: tuple(v.shape) for k, v in PointNet2Encoder(512).state_dict().items()}
    assert got == want
    assert set(PointNet2Encoder(384).state_dict()) - set(want) == {"proj.weight", "proj.bias"}


def test_local_descriptions_are_the_features_colour_and_position_at_each_token_centroid():
    enc = PointNet2Encoder(384).eval()
    pts = scene(np.random.default_rng(9))
    with torch.no_grad():
        plain = enc(pts, fps_start=3)
        tokens, local = enc(pts, fps_start=3, with_local=True)
        xyz = pts[..., :3]
        xyz1, f1 = enc.sa1(xyz, pts, fps_start=3)
        xyz2, f2 = enc.sa2(xyz1, f1, fps_start=3)
    assert torch.equal(tokens, plain) and local.shape == (1, 128, 160 + 256 + 6)
    centres = local[0, :, -3:] / 5.0 + xyz[0].mean(0)
    for c, row in zip(centres[:16], local[0, :16]):
        j = int(torch.cdist(c[None], xyz1[0]).argmin())
        k = int(torch.cdist(c[None], xyz2[0]).argmin())
        p = int(torch.cdist(c[None], xyz[0]).argmin())
        assert float(torch.dist(xyz2[0, k], c)) < 1e-5
        torch.testing.assert_close(row[:160], f1[0, j])
        torch.testing.assert_close(row[160:416], f2[0, k])
        torch.testing.assert_close(row[416:419], pts[0, p, 3:])
