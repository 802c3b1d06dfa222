"""The model learns: a few hundred steps on one synthetic scene cover the prompted object's grasps."""

from pathlib import Path

import torch

from model.io.checkpoint import load_checkpoint
from model.sampling.diffusion import Schedule, sample
from model.io.ga6d_io import Dataset
from model.geometry.grasp import poses_to_vectors
from model.evaluation.metrics import coverage_rate
from model.network.network import LGrasp6DNet
from model.network.text_encoder import get_text_encoder
from model.training.train import TrainConfig, train

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def _coverage(net, scene, text, gt):
    net.eval()
    ctx = net.encode_scene(torch.from_numpy(scene.points).float()[None], generator=torch.Generator().manual_seed(123))
    g = sample(net, Schedule.linear(200), ctx, text, 64, sampler="ddim", steps=50, npg=False,
               generator=torch.Generator().manual_seed(0))
    return coverage_rate(gt, g.numpy()), ctx


def test_a_few_hundred_steps_on_one_scene_cover_the_prompted_object(tmp_path):
    torch.manual_seed(0)
    cfg = TrainConfig(data=str(SCENES), out=str(tmp_path), max_steps=600, batch_scenes=4, grasps_per_scene=64,
                      checkpoint_every=600, log_every=100, max_scenes=1, split="all", freeze_encoder=True)
    state = load_checkpoint(train(cfg, progress=False))
    ds = Dataset(SCENES)
    scene = ds.load_scene(ds.scene_ids()[0])
    text = get_text_encoder("minilm").encode(scene.prompts)
    gt = poses_to_vectors(scene.grasps[0].poses, scene.grasps[0].widths)

    untrained = LGrasp6DNet(384)
    untrained.load_state_dict(state["model"])  # same frozen scene encoder ...
    fresh = LGrasp6DNet(384)
    for name, module in untrained.named_children():
        if name != "scene_encoder":  # ... but an untrained denoiser
            module.load_state_dict(getattr(fresh, name).state_dict())
    cr_untrained, _ = _coverage(untrained, scene, text[0], gt)

    trained = LGrasp6DNet(384)
    trained.load_state_dict(state["model"])
    cr_trained, ctx = _coverage(trained, scene, text[0], gt)
    assert cr_untrained < 0.1
    assert cr_trained >= 0.5

    with torch.no_grad():
        t_neg = trained.negative_embedding(ctx, text[:1])[0]
    to_prompt = (t_neg - text[0]).norm()
    to_nearest_other = min((t_neg - text[j]).norm() for j in range(1, len(text)))
    assert to_nearest_other < to_prompt


def test_the_segmentation_head_learns_the_named_objects_masks(tmp_path):
    """A few hundred steps of the dense segmentation loss on two demo scenes: the head's mask of each
    named object beats chance (every point, IoU = the object's share of the cloud) by a wide margin."""
    from model.sampling.detector import Detector
    from model.evaluation.metrics import mask_iou

    torch.manual_seed(0)
    cfg = TrainConfig(data=str(SCENES), out=str(tmp_path), max_steps=500, batch_scenes=4, grasps_per_scene=8,
                      checkpoint_every=500, log_every=100, max_scenes=2, split="all", freeze_encoder=True,
                      token_views=1, canonical_grasps=True, representation="centred", local_tokens=True,
                      ground_weight=0.2, anchor="mixture", segment=True, segment_weight=3.0, lr=1e-3)
    detector = Detector.from_checkpoint(train(cfg, progress=False), device="cpu")
    ds = Dataset(SCENES)
    sid = ds.scene_ids()[0]
    scene = ds.load_scene(sid)
    ious, chance = [], []
    for i, prompt in enumerate(scene.prompts):
        mask = scene.masks[i].astype(bool)
        ious.append(mask_iou(detector.segment(scene.points, prompt) > 0.5, mask))
        chance.append(mask.mean())
    assert sum(ious) / len(ious) > 0.5, f"IoU per object {ious}"
    assert sum(ious) / sum(chance) > 5, f"IoU {ious} against chance {chance}"
