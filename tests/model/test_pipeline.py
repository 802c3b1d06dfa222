"""The detection pipeline: exact checks, repair, delivery order, raw mode, the per-scene encoding cache."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from model.sampling.detector import Detector
from model.errors import InputError
from model.io.ga6d_io import Dataset
from model.geometry.grasp import MAX_WIDTH
from model.geometry.gripper import points_in_closing_volume, points_in_gripper
from model.sampling.pipeline import REPAIR_MOVES, Move, Pipeline, apply_move, check, deliver_order, repair, support
from model.sampling.plan import DetectRequest

SCENES = Path(__file__).resolve().parents[2] / "scenes"
SCENE = "synth-0-000000"


@pytest.fixture(scope="module")
def scene():
    ds = Dataset(SCENES)
    points = ds.load_points(SCENE)
    return points, ds.load_grasps(SCENE, 0)


@pytest.fixture(scope="module")
def pipeline(ckpt) -> Pipeline:
    return Pipeline(Detector.from_checkpoint(ckpt))


def _free_labels(points, grasps):
    """Ground-truth grasps of the demo scene that are collision-free and hold points (checked independently)."""
    xyz = points[:, :3]
    ok = ~points_in_gripper(xyz, grasps.poses, grasps.widths).any(1) & points_in_closing_volume(xyz, grasps.poses, grasps.widths).any(1)
    return grasps.poses[ok], grasps.widths[ok]


def test_check_is_the_cfr_rule_and_the_closing_volume(scene, sample_points, sample_grasps):
    for points, (_, poses, widths) in [(scene[0], (None, scene[1].poses, scene[1].widths)), (sample_points[0], sample_grasps[0])]:
        collides, held = check(points[:, :3].astype(float), poses, widths)
        np.testing.assert_array_equal(collides, points_in_gripper(points[:, :3], poses, widths).any(1))
        np.testing.assert_array_equal(held, points_in_closing_volume(points[:, :3], poses, widths).sum(1))


def _pushed_labels(scene, k: int, forward: float):
    """The first ``k`` free labelled grasps of the demo scene pushed ``forward`` m along their approach axis, and their checks."""
    points, grasps = scene
    xyz = points[:, :3].astype(float)
    poses, widths = _free_labels(points, grasps)
    pushed, w = apply_move(poses[:k], widths[:k], Move(f"forward {forward} m", back=-forward))
    return xyz, pushed, w, check(xyz, pushed, w)


def test_a_planted_collision_is_repaired_and_rechecked(scene):
    xyz, pushed, w, (collides, _) = _pushed_labels(scene, 20, 0.015)
    assert collides.any(), "pushing labelled grasps 1.5 cm into their object makes some collide"
    idx = np.nonzero(collides)[0]
    fixed_p, fixed_w, names, c, h = repair(xyz, pushed[idx], w[idx])
    assert any(names), "backing off frees at least one of them"
    for i, name in enumerate(names):
        truth_c = points_in_gripper(xyz, fixed_p[i : i + 1], fixed_w[i : i + 1]).any()
        truth_h = points_in_closing_volume(xyz, fixed_p[i : i + 1], fixed_w[i : i + 1]).sum()
        assert c[i] == truth_c and h[i] == truth_h
        if name:
            assert not truth_c and truth_h >= 1 and name in {m.name for m in REPAIR_MOVES}
        else:
            assert truth_c, "a grasp no move frees stays flagged as colliding"
    assert (fixed_w <= MAX_WIDTH).all()


def test_a_grasp_buried_in_the_table_is_never_delivered_as_passing(scene):
    xyz, buried, w, (collides, held) = _pushed_labels(scene, 1, 0.12)
    assert collides[0]
    _, _, names, c, h = repair(xyz, buried, w)
    assert names == [""] and c[0], "no small move frees a gripper 12 cm deep in the scene"
    passed = np.array([False, True, True])
    order = deliver_order(passed, np.array([0.99, 0.1, 0.5]), 3)
    assert order.tolist() == [2, 1, 0], "passing grasps first by score; the failing one, however well scored, last"


def test_support_is_twin_aware():
    v = np.zeros((3, 7))
    v[:, 6] = -0.3
    from model.geometry.grasp import twin_vectors

    v[1] = twin_vectors(v[:1])[0]  # the same physical grasp, the other pose
    v[2, 3] = 5.0
    assert support(v).tolist() == [1, 1, 0]


def _trimesh_collides(points: np.ndarray, poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Whether each grasp's marker holds a scene point, by trimesh's ray test on each of its convex prisms (a point
    inside an odd number of prisms is inside the marker, the reference rule): independent of ``model.geometry.gripper``'s own
    plane tests, which ``check`` and ``points_in_gripper`` share."""
    from trimesh.ray.ray_triangle import RayMeshIntersector

    from model.geometry.gripper import gripper_prisms

    out = np.zeros(len(widths), bool)
    for k, (pose, width) in enumerate(zip(poses, widths)):
        near = np.linalg.norm(points - pose[:3, 3], axis=1) < 0.3  # the marker is within 0.2 m of its origin
        inside = [RayMeshIntersector(p.apply_transform(pose)).contains_points(points[near]) for p in gripper_prisms(float(width))]
        out[k] = (np.sum(inside, axis=0) % 2 == 1).any()
    return out


def test_check_agrees_with_trimesh_on_free_and_colliding_grasps(scene):
    """Labelled (free) grasps, the same pushed 3 cm along their approach into the object, and closed to 1 cm (the
    fingers inside it): ``check`` and ``points_in_gripper`` against trimesh's ray test, grasp by grasp."""
    points, gt = scene
    xyz = points[:, :3].astype(float)
    free_poses, free_widths = gt.poses[:6], gt.widths[:6]
    pushed = free_poses.copy()
    pushed[:, :3, 3] += 0.03 * pushed[:, :3, 2]
    poses = np.concatenate([free_poses, pushed, free_poses])
    widths = np.concatenate([free_widths, free_widths, np.full(6, 0.01)])
    truth = _trimesh_collides(xyz, poses, widths)
    assert not truth[:6].any() and truth[6:].sum() >= 8, truth
    np.testing.assert_array_equal(check(xyz, poses, widths)[0], truth)
    np.testing.assert_array_equal(points_in_gripper(xyz, poses, widths).any(1), truth)


def test_delivery_is_n_grasps_passing_first_with_reasons(pipeline, scene):
    points = scene[0]
    out = pipeline.run(points, DetectRequest("Take the blue mug", n=12, steps=3, oversample=2))
    v = out.verdicts
    assert len(out.widths) == 12 and len(out.raw.widths) == 24
    assert v.passed.tolist() == sorted(v.passed.tolist(), reverse=True)
    xyz = points[:, :3].astype(float)
    collides = _trimesh_collides(xyz, out.poses, out.widths)  # not the pipeline's own geometry
    held = points_in_closing_volume(points[:, :3], out.poses, out.widths).sum(1)
    np.testing.assert_array_equal(v.collides, collides)
    np.testing.assert_array_equal(v.passed, ~collides & (held >= 1))
    for i, g in enumerate(out.grasps()):
        assert g["reason"].startswith("ok") == g["passed"] and g["rank"] == i + 1
    assert set(out.timings) == {"encode", "ground", "sample", "check", "repair", "score", "total"}


def test_raw_returns_the_samples_as_drawn(pipeline, scene):
    points = scene[0]
    out = pipeline.run(points, DetectRequest("Take the blue mug", n=8, steps=3, raw=True))
    plain = pipeline.detector.detect(points, "Take the blue mug", n=8, steps=3)
    np.testing.assert_allclose(out.poses, plain.poses)
    assert out.verdicts.repair == [""] * 8 and len(out.raw.widths) == 8


def test_a_kept_scene_encoding_gives_the_same_grasps(pipeline, scene):
    points = scene[0]
    fresh = Pipeline(pipeline.detector)
    first = fresh.run(points, DetectRequest("Take the blue mug", n=6, steps=3, seed=4))
    again = fresh.run(points, DetectRequest("Pick the pink bowl", n=6, steps=3, seed=4))
    assert len(fresh.scenes) == 1, "a further prompt on the same scene and seed reuses its encoding"
    uncached = fresh.detector.detect(points, "Pick the pink bowl", n=24, steps=3, seed=4)
    np.testing.assert_allclose(again.raw.poses, uncached.poses)
    assert not np.allclose(first.raw.poses, again.raw.poses)
    fresh.run(points, DetectRequest("Take the blue mug", n=6, steps=3, seed=5))
    assert len(fresh.scenes) == 2, "another seed is another encoding (its farthest-point start differs)"


@pytest.mark.parametrize("changes, message", [
    (dict(oversample=0), "oversample must be an integer in 1..8"),
    (dict(negatives=("the bowl",), npg=False), "negative prompts need negative guidance"),
    (dict(negative_mode="user", npg=True), "needs at least one negative prompt"),
    (dict(steps=500), "steps must be an integer in 1..200"),
    (dict(prompt="x" * 301), "at most 300 are allowed"),
])
def test_bad_requests_are_one_line_errors(pipeline, scene, changes, message):
    with pytest.raises(InputError, match=message):
        pipeline.run(scene[0], DetectRequest(**{"prompt": "Take the blue mug", "n": 4, **changes}))
