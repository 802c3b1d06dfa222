"""Cheap encoder training: sa2 at a subset of its centroids, the segmentation loss, resumable runs."""

from pathlib import Path

import pytest
import torch

from model.io.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from model.training.encoder_pretrain import PRETRAIN_KEY, PretrainConfig, centroid_iou, encode_level1, pretrain
from model.errors import LGrasp6DError
from model.io.ga6d_io import Dataset
from model.network.network import LGrasp6DNet
from model.network.pointnet2 import PointNet2Encoder
from model.training.train_data import PairDataset

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def test_a_subset_of_centroids_gets_the_features_of_the_full_set():
    """What makes a step cheap: sa2 computed at 64 of its 512 centroids equals the full layer's output there."""
    torch.manual_seed(0)
    enc = PointNet2Encoder(384).eval()
    points = torch.rand(2, 4096, 6)
    xyz = points[..., :3].contiguous()
    with torch.no_grad():
        xyz1, f1 = enc.sa1(xyz, points, fps_start=0)
        centres, full, index = enc.sa2(xyz1, f1, fps_start=0, return_index=True)
        pick = torch.randperm(512)[:64]
        part = enc.sa2.abstract(xyz1, f1, centres[:, pick])
    torch.testing.assert_close(part, full[:, pick], rtol=1e-5, atol=1e-5)


@pytest.fixture(autouse=True)
def own_text_cache(text_cache, tmp_path, monkeypatch):
    """Prompt embeddings from this test's own cache. Before prompts were embedded one at a time (issue 35), a row
    another test had cached differed from this test's batched one by ~1e-7, enough to move the learned IoU from
    0.305 to 0.203 (issue 36); the rows are now the same either way, and the test keeps its cache to itself."""
    from model.network.text_encoder import CACHE_ENV

    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "text-cache"))


@pytest.fixture
def start(tmp_path) -> Path:
    """A segmenting network with an untrained head (and a barely trained encoder), as a checkpoint."""
    torch.manual_seed(0)
    net = LGrasp6DNet(384, local_tokens=True, anchor="mixture", segment=True)
    config = {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized", "representation": "centred",
              "local_tokens": True, "anchor": "mixture", "segment": True}
    return save_checkpoint(tmp_path / "start.pt", net.state_dict(), config, "minilm", extra={"sampling": {"npg": True}})


def _config(start: Path, out: Path, steps: int) -> PretrainConfig:
    return PretrainConfig(data=str(SCENES), init=str(start), out=str(out), max_steps=steps, batch_scenes=4,
                          centroids=64, views=1, lr=2e-3, max_scenes=2, checkpoint_every=steps, log_every=steps)


def _iou(path: Path) -> float:
    state = load_checkpoint(path)
    net = LGrasp6DNet(384, local_tokens=True, anchor="mixture", segment=True)
    net.load_state_dict(state["model"])
    from model.network.text_encoder import get_text_encoder

    pairs = PairDataset(Dataset(SCENES), "all", 2)
    encoder = get_text_encoder("minilm")
    table = dict(zip(pairs.prompts(), encoder.encode(pairs.prompts())))
    levels = {sid: encode_level1(net, pairs.points(sid), 1, torch.Generator().manual_seed(1))
              for sid in dict.fromkeys(p.scene_id for p in pairs.pairs)}
    return centroid_iou(net, pairs, levels, lambda texts: torch.stack([table[t] for t in texts]))


def test_sa2_and_the_head_learn_the_named_objects_and_only_they_change(start, tmp_path):
    path = pretrain(_config(start, tmp_path / "run", 150), progress=False)
    before, after = _iou(start), _iou(path)
    assert after > 0.25 and after > before + 0.2, f"centroid IoU {before:.3f} -> {after:.3f}"
    old, new = load_checkpoint(start), load_checkpoint(path)
    changed = {k for k in old["model"] if not torch.equal(old["model"][k], new["model"][k])}
    assert changed and all(k.startswith(("scene_encoder.sa2.", "seg_")) for k in changed), sorted(changed)[:5]
    assert not any(k.endswith(("running_mean", "running_var")) for k in changed), "sa2's BatchNorm statistics are kept"
    assert new["config"] == old["config"] and new["extra"]["sampling"] == {"npg": True}, "a checkpoint of the same kind"


def test_a_resumed_run_ends_where_an_uninterrupted_one_does(start, tmp_path):
    straight = load_checkpoint(pretrain(_config(start, tmp_path / "a", 6), progress=False))
    pretrain(_config(start, tmp_path / "b", 3), progress=False)
    resumed = load_checkpoint(pretrain(_config(start, tmp_path / "b", 6), resume=True, progress=False))
    assert resumed["step"] == straight["step"] == 6
    for k, v in straight["model"].items():
        torch.testing.assert_close(resumed["model"][k], v, rtol=0, atol=0, msg=k)
    assert resumed["extra"][PRETRAIN_KEY]["config"]["max_steps"] == 6


def test_bad_settings_are_one_line_errors(start, tmp_path):
    with pytest.raises(LGrasp6DError, match="--centroids must be at most 512"):
        pretrain(PretrainConfig(data=str(SCENES), init=str(start), out=str(tmp_path), centroids=600))
    with pytest.raises(LGrasp6DError, match="no checkpoint at"):
        pretrain(PretrainConfig(data=str(SCENES), init=str(start), out=str(tmp_path / "none")), resume=True)
    plain = save_checkpoint(tmp_path / "plain.pt", LGrasp6DNet(384).state_dict(),
                            {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized"}, "minilm")
    with pytest.raises(CheckpointError, match="not a segmenting checkpoint"):
        pretrain(PretrainConfig(data=str(SCENES), init=str(plain), out=str(tmp_path / "p")))
