"""Denoiser: time embedding, reference parameter layout, cached keys/values vs nn.MultiheadAttention."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from model.errors import InputError
from model.network.network import LGrasp6DNet, SinusoidalTimeEmbedding
from model.network.reference_ops import predict_noise_reference

NOTES = Path(__file__).resolve().parents[3] / "shared" / "notes" / "reference-state-dict.txt"


def test_time_embedding_is_32_sin_32_cos():
    emb = SinusoidalTimeEmbedding(64)
    t = torch.tensor([0, 1, 200])
    out = emb(t)
    assert out.shape == (3, 64)
    torch.testing.assert_close(out[0], torch.cat([torch.zeros(32), torch.ones(32)]))
    i = torch.arange(32, dtype=torch.float64)
    f = torch.exp(-math.log(1e4) * i / 31)
    torch.testing.assert_close(out[2].double(), torch.cat([torch.sin(200 * f), torch.cos(200 * f)]), atol=1e-4, rtol=0)
    assert abs(float(emb.freqs[-1]) - 1e-4) < 1e-9  # the last frequency is exactly 1/10^4


@pytest.mark.skipif(not NOTES.is_file(), reason=f"{NOTES} not present")
def test_state_dict_is_the_references_at_512():
    want = {}
    for line in NOTES.read_text().splitlines():
        parts = line.split("\t")
        if len(parts) == 3 and parts[0].startswith("noise_predictor."):
            want[parts[0].removeprefix("noise_predictor.")] = tuple(int(x) for x in parts[1].strip("()").split(",") if x.strip())
    got = {k: tuple(v.shape) for k, v in LGrasp6DNet(512).state_dict().items()}
    assert got == want


def _net_and_context(dim=64, scenes=2, seed=0):
    torch.manual_seed(seed)
    net = LGrasp6DNet(dim).eval()
    tokens = torch.randn(scenes, 128, dim)
    return net, net.context_from_tokens(tokens), tokens


def test_cached_keys_values_equal_multihead_attention():
    net, ctx, tokens = _net_and_context()
    B, G, D = 2, 5, 64
    g = torch.randn(B, G, 7)
    t = torch.randint(1, 201, (B, G))
    text = torch.randn(B, G, D)
    with torch.no_grad():
        ours = net.predict_noise(g, t, text, ctx)
        ref = predict_noise_reference(
            net,
            g.reshape(-1, 7),
            t.reshape(-1),
            text.reshape(-1, D),
            tokens.repeat_interleave(G, 0),  # every query with its own copy of its scene's tokens
        ).view(B, G, 7)
    assert ours.shape == (B, G, 7)
    torch.testing.assert_close(ours, ref, atol=1e-5, rtol=1e-5)
    # and the grasps of different scenes really see different tokens
    with torch.no_grad():
        swapped = net.predict_noise(g, t, text, net.context_from_tokens(tokens.flip(0)))
    assert (swapped - ours).abs().max() > 1e-4


def test_text_mask_and_broadcast_text():
    net, ctx, _ = _net_and_context()
    g = torch.randn(2, 3, 7)
    text = torch.randn(2, 1, 64)
    with torch.no_grad():
        full = net.predict_noise(g, 10, text.expand(2, 3, 64), ctx)
        bcast = net.predict_noise(g, 10, text, ctx)
        masked = net.predict_noise(g, 10, text, ctx, text_mask=torch.zeros(2, 3, 1))
        empty = net.predict_noise(g, 10, torch.zeros(2, 3, 64), ctx)
    torch.testing.assert_close(full, bcast)
    torch.testing.assert_close(masked, empty)
    assert (masked - full).abs().max() > 1e-4


def test_negative_head_uses_the_token_mean():
    net, ctx, tokens = _net_and_context()
    text = torch.randn(2, 64)
    with torch.no_grad():
        got = net.negative_embedding(ctx, text)
        want = net.negative_net(tokens.mean(1) - text)
    torch.testing.assert_close(got, want)
    assert got.shape == (2, 64)


def test_bad_shapes_are_input_errors():
    net, ctx, _ = _net_and_context()
    with pytest.raises(InputError):
        net.predict_noise(torch.randn(3, 4, 7), 5, torch.randn(3, 4, 64), ctx)  # 3 grasp sets, 2 scenes
    with pytest.raises(InputError):
        net.predict_noise(torch.randn(2, 4, 6), 5, torch.randn(2, 4, 64), ctx)
    with pytest.raises(InputError):
        LGrasp6DNet(30)


def test_local_tokens_start_as_the_same_network_and_then_change_the_tokens():
    torch.manual_seed(0)
    base = LGrasp6DNet(64).eval()
    net = LGrasp6DNet(64, local_tokens=True).eval()
    net.load_state_dict(base.state_dict(), strict=False)
    tokens, local = torch.randn(2, 128, 64), torch.randn(2, 128, 422)
    g, t, text = torch.randn(2, 5, 7), torch.full((2, 5), 30), torch.randn(2, 1, 64)
    same = net.predict_noise(g, t, text, net.context_from_tokens(tokens, local))
    torch.testing.assert_close(same, base.predict_noise(g, t, text, base.context_from_tokens(tokens)))
    torch.nn.init.normal_(net.token_local[3].weight)
    assert not torch.allclose(net.predict_noise(g, t, text, net.context_from_tokens(tokens, local)), same)
    with pytest.raises(InputError, match="local"):
        net.context_from_tokens(tokens)
    with pytest.raises(InputError, match="local"):
        base.context_from_tokens(tokens, local)


def test_an_anchored_network_without_residual_samples_the_gaussian_prior_around_the_attended_token():
    """With final_net at zero the centre noise is the exact predictor of N(p, s^2): DDPM must sample it."""
    from model.sampling.diffusion import Schedule, sample
    from model.network.network import ANCHOR_SPREAD

    torch.manual_seed(0)
    schedule = Schedule.linear(200)
    net = LGrasp6DNet(32, local_tokens=True, anchor=True).eval()
    net.set_schedule(schedule.alpha_bars)
    torch.nn.init.zeros_(net.final_net[3].weight)
    torch.nn.init.zeros_(net.final_net[3].bias)
    p = torch.tensor([0.8, -0.4, 1.2])
    local = torch.zeros(1, 1, 422)
    local[..., -3:] = p  # one token: all attention on it, the anchor is its position
    ctx = net.context_from_tokens(torch.randn(1, 1, 32), local)
    with torch.no_grad():
        g = sample(net, schedule, ctx, torch.randn(32), 4000, sampler="ddpm", npg=False, eps_clip=None,
                   generator=torch.Generator().manual_seed(1))
    centres = g[:, 3:6]
    torch.testing.assert_close(centres.mean(0), p, atol=0.02, rtol=0)
    torch.testing.assert_close(centres.std(0), torch.full((3,), ANCHOR_SPREAD), atol=0.02, rtol=0)
    assert g[:, :3].std(0).min() > 0.9  # the other coordinates keep the N(0, 1) of a zero noise predictor


def test_anchor_needs_local_tokens_and_a_schedule():
    with pytest.raises(InputError, match="local_tokens"):
        LGrasp6DNet(32, anchor=True)
    net = LGrasp6DNet(32, local_tokens=True, anchor=True)
    ctx = net.context_from_tokens(torch.randn(1, 128, 32), torch.randn(1, 128, 422))
    with pytest.raises(InputError, match="set_schedule"):
        net.predict_noise(torch.randn(1, 2, 7), torch.full((1, 2), 5), torch.randn(1, 1, 32), ctx)


def _segmenting(dim: int = 32) -> tuple[LGrasp6DNet, object]:
    """A segmenting network with its residual at zero over 2 tokens and 4 fine centroids (2 per token)."""
    from model.sampling.diffusion import Schedule

    torch.manual_seed(0)
    net = LGrasp6DNet(dim, local_tokens=True, anchor="mean", segment=True).eval()
    net.set_schedule(Schedule.linear(200).alpha_bars)
    torch.nn.init.zeros_(net.final_net[3].weight)
    torch.nn.init.zeros_(net.final_net[3].bias)
    local = torch.zeros(1, 2 + 4, 422)
    local[0, :2, -3:] = torch.tensor([[1.0, 0, 0], [-1.0, 0, 0]])  # the two tokens
    local[0, 2:, -3:] = torch.tensor([[1.2, 0, 0], [0.8, 0.4, 0], [-1.2, 0, 0], [-0.8, 0, 0]])  # their centroids
    return net, net.context_from_tokens(torch.randn(1, 2, dim), local)


def test_the_segmentation_restricts_the_anchor_to_the_named_centroids():
    """Segment first, then grasp: logits that pick one centroid put the anchor (mean prior) exactly on it."""
    net, ctx = _segmenting()
    assert ctx.fine_parent.tolist() == [[0, 0, 1, 1]] and ctx.fine_share.tolist() == [[0.5, 0.5, 0.5, 0.5]]
    g, t, text = torch.zeros(1, 3, 7), torch.full((1, 3), 200), torch.randn(1, 1, 32)
    picked = torch.tensor([[[-30.0, 30.0, -30.0, -30.0]]]).expand(1, 3, 4)
    with torch.no_grad():
        eps = net.predict_noise(g, t, text, ctx, segment=picked)
        unrestricted = net.predict_noise(g, t, text, ctx, segment=torch.full((1, 3, 4), 30.0))
    ab = net.alpha_bars[200]
    # x = 0: the posterior-mean noise is -sqrt(1-ab) sqrt(ab) m / v, so it points away from the anchor m
    anchor = -eps[0, 0, 3:6] * (ab * 0.2**2 + 1 - ab) / ((1 - ab).sqrt() * ab.sqrt())
    torch.testing.assert_close(anchor, torch.tensor([0.8, 0.4, 0.0]), atol=1e-4, rtol=0)
    assert not torch.allclose(eps, unrestricted)


def test_segment_logits_computed_once_equal_the_per_step_ones():
    net, ctx = _segmenting()
    g, t, text = torch.randn(1, 5, 7), torch.full((1, 5), 40), torch.randn(1, 1, 32)
    with torch.no_grad():
        once = net.segment_logits(ctx, text).expand(1, 5, -1)
        torch.testing.assert_close(net.predict_noise(g, t, text, ctx, segment=once), net.predict_noise(g, t, text, ctx))
    assert once.shape == (1, 5, 4)


def test_segment_needs_an_anchor_and_the_fine_centroids():
    with pytest.raises(InputError, match="anchor"):
        LGrasp6DNet(32, local_tokens=True, segment=True)
    net = LGrasp6DNet(32, local_tokens=True, anchor="mixture", segment=True)
    with pytest.raises(InputError, match="fine"):
        net.context_from_tokens(torch.randn(1, 128, 32), torch.randn(1, 128, 422))
    with pytest.raises(InputError, match="segmentation head"):
        LGrasp6DNet(32).segment_logits(None, torch.randn(1, 1, 32))
