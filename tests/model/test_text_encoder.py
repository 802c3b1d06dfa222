"""Text encoders: offline MiniLM, the CLIP error without weights, the on-disk embedding cache."""

from __future__ import annotations

import pytest
import torch

from model.errors import InputError, LGrasp6DError
from model.network.text_encoder import CachedTextEncoder, TextEncoder, get_text_encoder


@pytest.fixture(scope="module")
def minilm():
    return get_text_encoder("minilm", cache_dir=False)


def test_minilm_is_384d_deterministic_and_semantic(minilm, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    prompts = ["grasp the red apple", "pick up the red apple", "hand me the screwdriver"]
    a = minilm.encode(prompts)
    b = minilm.encode(prompts[::-1])
    assert minilm.name == "minilm" and minilm.dim == 384
    assert a.shape == (3, 384) and a.dtype == torch.float32
    torch.testing.assert_close(a, b.flip(0), atol=1e-6, rtol=0)
    torch.testing.assert_close(a.norm(dim=1), torch.ones(3), atol=1e-5, rtol=0)
    sim = a @ a.T
    assert sim[0, 1] > sim[0, 2] + 0.3 and sim[0, 1] > sim[1, 2] + 0.3
    assert minilm.encode([]).shape == (0, 384)


def test_a_prompt_gives_the_same_row_in_any_batch_and_at_any_thread_count(minilm):
    """Workers on other machines, the viewer and the API must embed a prompt alike, bit for bit: a lift's doubts and an
    evaluation's metrics are then the same for any number of workers."""
    prompts = ["grasp the red apple on the left", "mug", "pick up the small blue plastic bottle near the plate please"]
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        batch = minilm.encode(prompts)
        torch.set_num_threads(1)
        alone = torch.cat([minilm.encode([p]) for p in prompts])
    finally:
        torch.set_num_threads(before)
    assert torch.equal(batch, alone)
    assert torch.get_num_threads() == before, "the caller's thread count is left as it was"


def test_bad_prompts_are_input_errors(minilm):
    for bad in ([""], ["   "], [None], "a single string"):
        with pytest.raises(InputError):
            minilm.encode(bad)


def test_clip_without_weights_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.delenv("LGRASP6D_CLIP_WEIGHTS", raising=False)
    with pytest.raises(LGrasp6DError) as err:
        get_text_encoder("clip", cache_dir=False)
    msg = str(err.value)
    assert "LGRASP6D_CLIP_WEIGHTS" in msg and "laion2b_s34b_b79k" in msg and "\n" not in msg
    missing = tmp_path / "nope.bin"
    with pytest.raises(LGrasp6DError, match="nope.bin"):
        get_text_encoder("clip", cache_dir=False, clip_weights=missing)
    with pytest.raises(LGrasp6DError, match="unknown text encoder"):
        get_text_encoder("bert")


class CountingEncoder(TextEncoder):
    name, dim = "fake", 4

    def __init__(self):
        self.seen: list[str] = []

    def _encode(self, prompts):
        self.seen += prompts
        return torch.tensor([[len(p), p.count("a"), 1.0, -1.0] for p in prompts])


def test_cache_encodes_each_prompt_once(tmp_path):
    inner = CountingEncoder()
    cached = CachedTextEncoder(inner, tmp_path)
    first = cached.encode(["a cup", "a plate", "a cup"])
    assert inner.seen == ["a cup", "a plate"]
    again = CachedTextEncoder(CountingEncoder(), tmp_path)  # a new process: served from disk
    second = again.encode(["a plate", "a cup", "the fork"])
    assert again.encoder.seen == ["the fork"]
    torch.testing.assert_close(second[:2], first[[1, 0]])
    assert (tmp_path / "fake-v2.sqlite").is_file()
    assert cached.name == "fake" and cached.dim == 4


def test_cached_minilm_matches_uncached(minilm, tmp_path):
    cached = CachedTextEncoder(minilm, tmp_path)
    prompts = ["the blue mug", "the green bottle"]
    torch.testing.assert_close(cached.encode(prompts), minilm.encode(prompts))
    torch.testing.assert_close(CachedTextEncoder(minilm, tmp_path).encode(prompts[::-1]), minilm.encode(prompts[::-1]))
