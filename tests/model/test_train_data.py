import numpy as np
import pytest
import torch

from model.errors import LGrasp6DError
from model.io.ga6d_io import Dataset, Grasps, Scene, write_scene
from model.training.train_data import PairDataset, split_ids


def test_split_is_sorted_80_20():
    ids = [f"s{i:02d}" for i in range(10)][::-1]
    assert split_ids(ids, "train") == [f"s{i:02d}" for i in range(8)]
    assert split_ids(ids, "test") == ["s08", "s09"]
    assert split_ids(ids, "all") == sorted(ids)
    with pytest.raises(LGrasp6DError, match="unknown split"):
        split_ids(ids, "val")


def _write(root, sid, n_objects, seed):
    rng = np.random.default_rng(seed)
    points = np.c_[rng.normal(size=(64, 3)), rng.uniform(size=(64, 3))]
    grasps = {}
    for i in range(n_objects):
        poses = np.tile(np.eye(4), (3 + i, 1, 1))
        poses[:, :3, 3] = rng.normal(size=(3 + i, 3))
        grasps[i] = Grasps(poses, np.full(3 + i, 0.08))
    prompts = [f"Grasp the object {sid}-{i}" for i in range(n_objects)]
    masks = {i: np.arange(64) % n_objects == i for i in range(n_objects)}
    write_scene(root, Scene(sid, points, masks, grasps, prompts))


def test_batches_hold_k_grasps_per_pair_and_masked_negatives(tmp_path):
    _write(tmp_path, "a", 2, 0)
    _write(tmp_path, "b", 1, 1)
    pairs = PairDataset(Dataset(tmp_path), split="all")
    assert [(p.scene_id, p.obj, len(p.negatives)) for p in pairs.pairs] == [("a", 0, 1), ("a", 1, 1), ("b", 0, 0)]
    assert set(pairs.prompts()) == {"Grasp the object a-0", "Grasp the object a-1", "Grasp the object b-0"}

    def embed(texts):
        return torch.tensor([[float(len(t)), float(t[-1] == "1")] for t in texts])

    batch = pairs.batch([0, 2], grasps_per_pair=5, embed=embed, rng=np.random.default_rng(0))
    assert batch.points.shape == (2, 64, 6) and batch.grasps.shape == (2, 5, 7) and batch.text.shape == (2, 2)
    assert batch.negative_mask.tolist() == [[True], [False]]
    assert batch.negatives[0, 0, 1] == 1.0  # scene a, object 0: its negative is object 1's prompt
    own = torch.from_numpy(pairs.pairs[0].grasps)
    assert all(any(torch.allclose(g, o) for o in own) for g in batch.grasps[0])
    assert not batch.other_mask.any(), "other objects' grasps are drawn only when asked for"

    rng = np.random.default_rng(0)
    with_others = pairs.batch([0, 2], grasps_per_pair=5, embed=embed, rng=rng, with_others=True)
    assert with_others.other_mask.tolist() == [True, False], "scene b has no other object"
    mate = torch.from_numpy(pairs.pairs[1].grasps)  # scene a's other object
    assert all(any(torch.allclose(g, o) for o in mate) for g in with_others.other_grasps[0])


def test_a_dataset_without_trainable_pairs_is_a_clear_error(tmp_path, samples_root):
    with pytest.raises(LGrasp6DError, match="no scene in the train split"):
        PairDataset(Dataset(samples_root), "train")  # the public samples: no scene is complete
