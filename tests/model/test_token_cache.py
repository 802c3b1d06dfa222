import numpy as np
import torch

from model.network.network import LGrasp6DNet
from model.training.token_cache import TokenCache, encoder_key


def test_cache_returns_what_was_put_only_for_the_same_points(tmp_path):
    cache = TokenCache(tmp_path, "k")
    pts = np.random.default_rng(0).random((100, 6), dtype=np.float32)
    enc = (torch.randn(2, 128, 8), torch.randn(2, 128, 4))
    assert cache.get("s", pts) is None
    cache.put("s", pts, enc)
    tokens, local = cache.get("s", pts)
    assert torch.equal(tokens, enc[0]) and torch.equal(local, enc[1])
    edited = pts.copy()
    edited[0, 0] += 1
    assert cache.get("s", edited) is None  # an edited scene is re-encoded
    (tmp_path / "k" / "s.pt").write_bytes(b"truncated")
    assert cache.get("s", pts) is None  # a broken file is recomputed, not an error


def test_key_follows_the_encoder_weights_and_settings():
    torch.manual_seed(0)
    a, b = LGrasp6DNet(32).scene_encoder, LGrasp6DNet(32).scene_encoder
    key = encoder_key(a, local=True, views=2, seed=0)
    assert key == encoder_key(a, local=True, views=2, seed=0)
    assert len({key, encoder_key(b, local=True, views=2, seed=0), encoder_key(a, local=False, views=2, seed=0),
                encoder_key(a, local=True, views=3, seed=0), encoder_key(a, local=True, views=2, seed=1)}) == 5
