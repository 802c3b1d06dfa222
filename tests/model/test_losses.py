"""The training objective: noise and negative-embedding terms, the grounding term, prompt dropout."""

from __future__ import annotations

import torch

from model.training.losses import training_loss
from model.network.network import LGrasp6DNet





def test_training_loss_terms(small, monkeypatch):
    _, _, s = small
    torch.manual_seed(1)
    net = LGrasp6DNet(32)
    tokens = torch.randn(2, 128, 32)
    monkeypatch.setattr(net, "encode_scene", lambda points, generator=None: net.context_from_tokens(tokens))
    text = torch.randn(2, 32)
    negatives = torch.randn(2, 3, 32)
    mask = torch.tensor([[True, True, False], [False, False, False]])  # scene 1 has no other object
    g0 = torch.randn(2, 16, 7)
    out = training_loss(net, s, None, g0, text, negatives, mask, generator=torch.Generator().manual_seed(0))
    pred = net.negative_embedding(net.context_from_tokens(tokens), text)
    want_neg = (pred[0] - negatives[0, :2]).pow(2).sum(-1).min()
    torch.testing.assert_close(out.negative, want_neg.detach())
    torch.testing.assert_close(out.total.detach(), 0.9 * out.noise + 0.1 * out.negative)
    out.total.backward()
    assert net.negative_net[0].weight.grad.abs().sum() > 0 and net.grasp_encoder.net[0].weight.grad.abs().sum() > 0
    l2 = training_loss(net, s, None, g0, text, negatives, mask, generator=torch.Generator().manual_seed(0), squared=False)
    torch.testing.assert_close(l2.negative, want_neg.sqrt().detach())


def test_grounding_loss_is_the_attention_mass_on_the_prompted_objects_tokens(small):
    _, _, s = small
    torch.manual_seed(2)
    net = LGrasp6DNet(32)
    ctx = net.context_from_tokens(torch.randn(2, 128, 32))
    text, g0 = torch.randn(2, 32), torch.randn(2, 8, 7)
    negatives, mask = torch.randn(2, 1, 32), torch.ones(2, 1, dtype=torch.bool)
    targets = torch.zeros(2, 128, dtype=torch.bool)
    targets[0, :5] = True  # scene 1: no token on the object, so it adds nothing
    gen = lambda: torch.Generator().manual_seed(4)  # noqa: E731
    plain = training_loss(net, s, None, g0, text, negatives, mask, generator=gen(), context=ctx)
    out = training_loss(net, s, None, g0, text, negatives, mask, generator=gen(), context=ctx,
                        token_targets=targets, ground_weight=0.5)
    assert plain.ground is None
    torch.testing.assert_close(out.noise, plain.noise)  # the same draws, the same noise prediction
    # by hand: replay the draws, take the attention weights, the mass on tokens 0..4 of scene 0
    g = gen()
    t = torch.randint(1, s.T + 1, (2, 8), generator=g)
    noise = torch.randn((2, 8, 7), generator=g)
    keep = torch.rand((2, 8, 1), generator=g) >= 0.1
    _, att = net.predict_noise(s.q_sample(g0, t, noise), t, text.unsqueeze(1), ctx, text_mask=keep.float(),
                               with_attention=True)
    mass = att.mean(1)[0, :, :5].sum(-1)
    want = -torch.log(mass[keep[0, :, 0]]).mean()
    torch.testing.assert_close(out.ground, want.detach())
    torch.testing.assert_close(out.total.detach(), 0.9 * out.noise + 0.1 * out.negative + 0.5 * out.ground)
    out.total.backward()
    grad = net.cross_attention.in_proj_weight.grad
    assert grad is not None and grad.abs().sum() > 0
    # with token_any the prompt-dropped rows count too, towards the tokens of any object
    anything = torch.zeros(2, 128, dtype=torch.bool)
    anything[:, :20] = True
    both = training_loss(net, s, None, g0, text, negatives, mask, generator=gen(), context=ctx,
                         token_targets=targets, token_any=anything, ground_weight=0.5)
    wanted = torch.where(keep, targets.unsqueeze(1).expand(-1, 8, -1), anything.unsqueeze(1))
    mass_all = (att.mean(1) * wanted).sum(-1)
    torch.testing.assert_close(both.ground, -torch.log(mass_all[wanted.any(-1)]).mean().detach())


def test_training_drops_the_prompt_at_p(small, monkeypatch):
    _, _, s = small
    net = LGrasp6DNet(32)
    ctx = net.context_from_tokens(torch.randn(1, 128, 32))
    monkeypatch.setattr(net, "encode_scene", lambda points, generator=None: ctx)
    masks = []
    real = net.predict_noise

    def spy(g, t, text, context, text_mask=None, **kw):
        masks.append(text_mask)
        return real(g, t, text, context, text_mask, **kw)

    monkeypatch.setattr(net, "predict_noise", spy)
    g0 = torch.randn(1, 20000, 7)
    training_loss(net, s, None, g0, torch.randn(1, 32), torch.randn(1, 1, 32), torch.ones(1, 1, dtype=torch.bool),
                  generator=torch.Generator().manual_seed(0))
    kept = masks[0].mean().item()
    assert masks[0].shape == (1, 20000, 1) and abs(kept - 0.9) < 0.01


def test_the_negative_branch_learns_the_other_objects_grasps_through_the_negative_head(small):
    """Its noise loss is the denoiser's error on other objects' grasps under t~, with the gradient in negative_net;
    rows without another object add nothing; grounding rewards attention on the other objects' tokens."""
    from model.training.losses import NegativeTargets

    _, _, s = small
    torch.manual_seed(2)
    net = LGrasp6DNet(32)
    ctx = net.context_from_tokens(torch.randn(2, 128, 32))
    text, negatives, mask = torch.randn(2, 32), torch.randn(2, 1, 32), torch.ones(2, 1, dtype=torch.bool)
    g0, others = torch.randn(2, 8, 7), torch.randn(2, 8, 7)
    gen = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    base = training_loss(net, s, None, g0, text, negatives, mask, generator=gen(), context=ctx)
    assert base.branch is None
    tokens = torch.zeros(2, 128, dtype=torch.bool)
    tokens[:, :10] = True
    other = NegativeTargets(others, torch.tensor([True, False]), tokens, weight=0.5)
    out = training_loss(net, s, None, g0, text, negatives, mask, generator=gen(), context=ctx, other=other, ground_weight=0.2)
    assert out.branch is not None and out.branch_ground is not None
    torch.testing.assert_close(out.noise, base.noise), "the prompted branch's loss is unchanged"
    torch.testing.assert_close(out.total.detach(), base.total.detach() + 0.5 * (out.branch + 0.2 * out.branch_ground))
    only = training_loss(net, s, None, g0, text, negatives, mask, generator=gen(), context=ctx, other=other, ground_weight=0.2)
    net.zero_grad()
    (only.total - training_loss(net, s, None, g0, text, negatives, mask, generator=gen(), context=ctx).total).backward()
    assert net.negative_net[3].weight.grad.abs().sum() > 0, "the branch's loss reaches the negative head"
    flipped = NegativeTargets(others, torch.tensor([False, True]), tokens, weight=0.5)
    out_b = training_loss(net, s, None, g0, text, negatives, mask, generator=gen(), context=ctx, other=flipped, ground_weight=0.2)
    assert not torch.isclose(out_b.branch, out.branch), "only rows with another object count"
    none = NegativeTargets(others, torch.tensor([False, False]), tokens, weight=0.5)
    assert training_loss(net, s, None, g0, text, negatives, mask, generator=gen(), context=ctx, other=none).branch is None
