"""Lifting 2D rectangles to 6-DoF against the generator's exact truth (``truth_6d/``)."""

import numpy as np
import pytest

from annotate.lift.ga2d_io import GA2DDataset
from annotate.lift.lift import centre_depth, cloud_from_depth, lift_geometry, lift_rects, scene_seed
from annotate.lift.lift_convention import intrinsics, pose_to_rect
from model.errors import InputError
from model.geometry.grasp import MAX_WIDTH


def _angle(a, b, symmetric=False):
    cos = np.einsum("ni,ni->n", a, b)
    if symmetric:
        cos = np.abs(cos)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def test_lifted_grasps_match_the_truth(synth_root):
    ds = GA2DDataset(synth_root)
    ok, total = 0, 0
    for sid in ds.scene_ids():
        s = ds.load_scene(sid)
        lifted = lift_geometry(sid, s.image, s.depth, s.masks, s.rects, s.prompts)
        for i, obj in lifted.objects.items():
            truth = s.truth[i]
            keep = np.isfinite(obj.widths)
            centre = np.linalg.norm(obj.poses[keep, :3, 3] - truth.poses[keep, :3, 3], axis=1) < 0.005
            approach = _angle(obj.poses[keep, :3, 2], truth.poses[keep, :3, 2]) < 2.0
            closing = _angle(obj.poses[keep, :3, 0], truth.poses[keep, :3, 0], symmetric=True) < 3.0
            width = np.abs(obj.widths[keep] - truth.widths[keep]) < 0.005
            ok += int((centre & approach & closing & width).sum())
            total += len(obj.widths)
    assert total > 100
    assert ok / total >= 0.95, f"only {ok}/{total} lifted grasps are within 5 mm / 2° / 3° / 5 mm of the truth"


def test_centre_depth_prefers_the_object_at_an_edge():
    depth = np.full((4, 4), 1.0)
    depth[:, 2:] = 0.6  # object on the right half
    mask = np.zeros((4, 4), bool)
    mask[:, 2:] = True
    x, y = np.array([2.0]), np.array([2.0])  # exactly between table and object pixel centres
    assert np.isclose(centre_depth(depth, None, x, y)[0], 0.8)
    assert np.isclose(centre_depth(depth, mask, x, y)[0], 0.6)
    depth[:] = 0
    assert np.isnan(centre_depth(depth, mask, x, y)[0])


def test_too_wide_and_no_depth_are_dropped_with_their_reason():
    K = intrinsics(416)
    depth = np.full((416, 416), 0.8)
    depth[:50, :50] = 0.0
    f = K[0, 0]
    wide = MAX_WIDTH * 1.2 * f / 0.8
    rects = np.array([[1, 208, 208, 40, 8, 0], [1, 208, 208, wide, 8, 0], [1, 10, 10, 40, 8, 0]], float)
    obj = lift_rects(rects, depth, None, K)
    assert obj.reasons == [None, "too_wide", "no_depth"]
    assert np.isnan(obj.poses[2]).all()
    back = pose_to_rect(obj.poses[:1], obj.widths[:1], K)
    assert np.allclose(back[0, [0, 1, 2, 4]], rects[0, [1, 2, 3, 5]], atol=1e-6)


def test_cloud_is_8192_points_with_masks_and_the_same_for_the_same_scene():
    K = intrinsics(64)
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (64, 64, 3), dtype=np.uint8)
    depth = np.full((64, 64), 0.7)
    mask = np.zeros((64, 64), bool)
    mask[20:30, 20:30] = True
    pts, masks = cloud_from_depth(image, depth, {0: mask}, K, scene_seed("a"))
    assert pts.shape == (8192, 6) and np.allclose(pts[:, 2], 0.7)
    assert 0 < masks[0].mean() < 0.1
    again, _ = cloud_from_depth(image, depth, {0: mask}, K, scene_seed("a"))
    assert np.array_equal(pts, again)
    with pytest.raises(InputError, match=r"the depth map has no valid \(positive, finite\) pixel"):
        cloud_from_depth(image, np.zeros((64, 64)), {}, K, 0)
