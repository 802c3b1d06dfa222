"""The post-processing filters: python-fcl collision (cross-checked) and the closing-volume test."""

import numpy as np

from annotate.lift.grasp_filters import apply_filters
from model.geometry.collider import SceneCollider
from annotate.lift.lift import LiftedObject
from model.geometry.gripper import points_in_gripper


def _box_cloud(rng, centre, half, n):
    return centre + rng.uniform(-half, half, (n, 3))


def _scene():
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.3, 0.3, 6000), np.full(6000, 0.1), rng.uniform(0.5, 0.9, 6000)]
    obj = _box_cloud(rng, np.array([0.0, 0.06, 0.7]), np.array([0.02, 0.04, 0.02]), 2192)
    points = np.concatenate([table, obj])
    mask = np.r_[np.zeros(6000, np.uint8), np.ones(2192, np.uint8)]
    return np.c_[points, np.full((len(points), 3), 0.5)], mask


def _pose(centre, approach=(0, 1, 0), closing=(1, 0, 0)):
    """Palm 0.155 m before ``centre`` along ``approach`` (grasp z), closing along x."""
    z = np.asarray(approach, float)
    x = np.asarray(closing, float)
    P = np.eye(4)
    P[:3, 0], P[:3, 1], P[:3, 2] = x, np.cross(z, x), z
    P[:3, 3] = np.asarray(centre) - 0.155 * z
    return P


def test_planted_grasps_get_the_right_reason():
    points, mask = _scene()
    good = _pose([0.0, 0.049, 0.7])  # from above, fingertips 1 cm over the table, either side of the object
    into_table = _pose([0.0, 0.1, 0.5])  # fingers sink through the table
    beside = _pose([0.15, 0.049, 0.7])  # in the air next to the object
    poses = np.stack([good, into_table, beside])
    widths = np.array([0.08, 0.08, 0.08])
    obj = LiftedObject(poses, widths, [None, None, None], np.zeros((3, 6)))
    out = apply_filters(points, mask, obj, SceneCollider(points))
    assert out.reasons == [None, "collision", "misses_object"]


def test_fcl_agrees_with_the_vectorised_marker_test():
    rng = np.random.default_rng(1)
    points, _ = _scene()
    poses = []
    for _ in range(300):
        c = np.array([rng.uniform(-0.1, 0.1), rng.uniform(0.0, 0.1), rng.uniform(0.6, 0.8)])
        a = rng.normal(size=3) + [0, 3, 0]
        a /= np.linalg.norm(a)
        x = np.cross(a, rng.normal(size=3))
        poses.append(_pose(c, a, x / np.linalg.norm(x)))
    poses = np.stack(poses)
    widths = rng.uniform(0.02, 0.2, len(poses))
    fcl_hit = SceneCollider(points).collides(poses, widths)
    vec_hit = points_in_gripper(points[:, :3], poses, widths, rule="union").any(1)
    assert 20 < vec_hit.sum() < 280, "the sample must hold both outcomes"
    assert (fcl_hit | ~vec_hit).all(), "fcl's cylinders contain the inscribed prisms: every prism hit is an fcl hit"
    assert (fcl_hit == vec_hit).mean() >= 0.97
