import json

import pytest

from model.io.checkpoint import load_checkpoint
from model.errors import LGrasp6DError
from model.training.train import TrainConfig, train

SCENES = pytest.importorskip("pathlib").Path(__file__).resolve().parents[2] / "scenes"


def _cfg(out, steps):
    return TrainConfig(data=str(SCENES), out=str(out), max_steps=steps, batch_scenes=1, grasps_per_scene=4,
                       checkpoint_every=2, log_every=1, max_scenes=2, split="all")


def test_short_run_writes_checkpoint_log_and_plot_then_resumes(tmp_path):
    path = train(_cfg(tmp_path, 2), progress=False)
    first = load_checkpoint(path, text_encoder="minilm")
    assert first["step"] == 2 and first["config"]["dim"] == 384 and first["config"]["width"] == "normalized"
    assert (tmp_path / "loss.png").stat().st_size > 1000
    train(_cfg(tmp_path, 3), resume=True, progress=False)
    rows = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [1, 2, 3]
    assert all(r["loss"] > 0 for r in rows)
    assert load_checkpoint(path)["step"] == 3


def test_resume_without_checkpoint_and_bad_sizes_are_clear_errors(tmp_path):
    with pytest.raises(LGrasp6DError, match="no checkpoint"):
        train(_cfg(tmp_path, 1), resume=True, progress=False)
    cfg = _cfg(tmp_path, 0)
    with pytest.raises(LGrasp6DError, match="at least 1"):
        train(cfg, progress=False)


def test_local_tokens_run_starts_from_a_checkpoint_and_loads_in_the_detector(tmp_path):
    """--init copies every fitting tensor; the added token_local starts at zero (the same network)."""
    import dataclasses

    import torch

    from model.sampling.detector import Detector

    base = train(_cfg(tmp_path / "base", 1), progress=False)
    cfg = dataclasses.replace(_cfg(tmp_path / "local", 1), local_tokens=True, freeze_encoder=True, token_views=1,
                              init=str(base), lr=0.0, weight_decay=0.0)
    path = train(cfg, progress=False)
    before, after = load_checkpoint(base)["model"], load_checkpoint(path)
    assert after["config"]["local_tokens"] is True
    shared = [k for k in before if not k.endswith("num_batches_tracked")]
    assert all(torch.equal(before[k], after["model"][k]) for k in shared)  # lr 0: copied, unchanged
    assert float(after["model"]["token_local.3.weight"].abs().sum()) == 0.0
    detector = Detector.from_checkpoint(path)
    assert detector.net.local_tokens
    without = Detector.from_checkpoint(base)  # same weights without the module: the same grasps
    import numpy as np

    from model.io.ga6d_io import Dataset

    data = Dataset(str(SCENES))
    points = data.load_points(data.scene_ids()[0])
    a = detector.detect(points, "grasp the mug", n=8, steps=5, seed=3)
    b = without.detect(points, "grasp the mug", n=8, steps=5, seed=3)
    np.testing.assert_allclose(a.poses, b.poses, atol=1e-4)


def test_init_from_a_checkpoint_of_another_width_is_a_clear_error(tmp_path):
    import dataclasses

    from model.io.checkpoint import save_checkpoint

    bad = save_checkpoint(tmp_path / "bad.pt", {}, {"dim": 512}, "minilm")
    with pytest.raises(LGrasp6DError, match="width 512"):
        train(dataclasses.replace(_cfg(tmp_path / "run", 1), init=str(bad)), progress=False)


def test_grounding_run_logs_its_loss_and_needs_cached_local_tokens(tmp_path):
    import dataclasses

    cfg = dataclasses.replace(_cfg(tmp_path / "g", 4), local_tokens=True, freeze_encoder=True, token_views=2,
                              ground_weight=0.2, representation="centred", batch_scenes=4)
    path = train(cfg, progress=False)
    rows = [json.loads(line) for line in (tmp_path / "g" / "log.jsonl").read_text().splitlines()]
    assert all(r["ground"] >= 0 for r in rows) and any(r["ground"] > 0 for r in rows)
    config = load_checkpoint(path)["config"]
    assert config["eps_clip"] is None and config["local_tokens"] is True
    with pytest.raises(LGrasp6DError, match="--freeze-encoder and --local-tokens"):
        train(dataclasses.replace(cfg, freeze_encoder=False), progress=False)
    with pytest.raises(LGrasp6DError, match="eps-clip"):
        train(dataclasses.replace(cfg, eps_clip=0.0), progress=False)


def test_token_targets_mark_the_tokens_whose_centroid_is_a_point_of_the_prompted_object():
    import numpy as np
    import torch

    from model.io.ga6d_io import Dataset
    from model.network.network import LGrasp6DNet
    from model.training.train import _frozen_tokens, _token_targets
    from model.training.train_data import PairDataset

    pairs = PairDataset(Dataset(str(SCENES)), "all", max_scenes=1)
    net = LGrasp6DNet(384, local_tokens=True)
    tokens = _frozen_tokens(net, pairs, torch.device("cpu"), seed=0, views=2)
    targets, any_object = _token_targets(pairs, tokens)
    assert len(targets) == len(pairs) and all(t.shape == (2, 128) for t in targets)
    for pair, target in zip(pairs.pairs, targets):
        xyz = pairs.points(pair.scene_id)[:, :3]
        centres = tokens[pair.scene_id][1][..., -3:].numpy() / 5.0 + xyz.mean(0)
        nearest = np.linalg.norm(centres[..., None, :] - xyz, axis=-1).argmin(-1)  # (2, 128) input point
        np.testing.assert_array_equal(target.numpy(), pairs.mask(pair)[nearest])
        np.testing.assert_array_equal(any_object[pair.scene_id].numpy(), pairs.objects_mask(pair.scene_id)[nearest])
        assert bool((any_object[pair.scene_id] >= target).all())  # the object's tokens are object tokens
    assert sum(int(t.sum()) for t in targets) > 0


def test_token_cache_serves_a_second_run_the_same_encodings(tmp_path, monkeypatch):
    import dataclasses

    import torch

    from model.training import train as train_module

    cfg = dataclasses.replace(_cfg(tmp_path / "a", 1), freeze_encoder=True, token_views=2, local_tokens=True,
                              token_cache=str(tmp_path / "cache"))
    train(cfg, progress=False)
    files = list((tmp_path / "cache").glob("*/*.pt"))
    assert len(files) == 2  # max_scenes=2
    calls = []
    real = train_module.LGrasp6DNet.encode_tokens
    monkeypatch.setattr(train_module.LGrasp6DNet, "encode_tokens", lambda *a, **k: calls.append(1) or real(*a, **k))
    train(dataclasses.replace(cfg, out=str(tmp_path / "b")), progress=False)
    assert calls == []
    a = torch.load(files[0], weights_only=True)
    assert a["tokens"].shape == (2, 128, 384) and a["local"].shape == (2, 128, 422)


def test_adding_the_anchor_to_a_trained_model_zeroes_its_centre_outputs_and_checks_its_needs(tmp_path):
    import dataclasses

    import torch

    base = train(dataclasses.replace(_cfg(tmp_path / "base", 1), local_tokens=True, freeze_encoder=True,
                                     token_views=1, representation="centred"), progress=False)
    cfg = dataclasses.replace(_cfg(tmp_path / "anchor", 1), local_tokens=True, freeze_encoder=True, token_views=1,
                              representation="centred", anchor=True, init=str(base), lr=0.0, weight_decay=0.0)
    state = load_checkpoint(train(cfg, progress=False))
    before = load_checkpoint(base)["model"]["final_net.3.weight"]
    after = state["model"]["final_net.3.weight"]
    assert state["config"]["anchor"] is True
    assert float(after[3:6].abs().sum()) == 0.0 and torch.equal(after[:3], before[:3]) and torch.equal(after[6:], before[6:])
    with pytest.raises(LGrasp6DError, match="--anchor needs"):
        train(dataclasses.replace(cfg, representation="se3"), progress=False)
