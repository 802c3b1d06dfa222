import numpy as np

from annotate.lift.lift_convention import (
    FINGERTIP_BEYOND_SURFACE,
    PALM_OFFSET,
    back_project,
    describable,
    intrinsics,
    pose_centre,
    pose_to_rect,
    rect_to_pose,
)
from model.geometry.gripper import FINGER_TIP

K = intrinsics()


def _rects(n, rng):
    return np.stack([rng.uniform(20, 396, n), rng.uniform(20, 396, n), rng.uniform(20, 120, n), rng.uniform(5, 20, n), rng.uniform(-89.9, 89.9, n)], 1)


def test_field_of_view_and_principal_point():
    assert np.isclose(np.degrees(2 * np.arctan(208 / K[0, 0])), 55.0)
    assert K[0, 2] == 208 and K[1, 2] == 208


def test_round_trip_and_geometry():
    rng = np.random.default_rng(0)
    rects, depth = _rects(200, rng), rng.uniform(0.4, 1.2, 200)
    poses, widths = rect_to_pose(rects, depth, K)
    R = poses[:, :3, :3]
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12) and np.allclose(np.linalg.det(R), 1)
    surface = back_project(rects[:, 0], rects[:, 1], depth, K)
    assert np.allclose(pose_centre(poses), surface)
    assert np.allclose(np.linalg.norm(surface - poses[:, :3, 3], axis=1), PALM_OFFSET)
    tips = poses[:, :3, 3] + FINGER_TIP * poses[:, :3, 2]
    assert np.allclose(np.linalg.norm(tips - surface, axis=1), FINGERTIP_BEYOND_SURFACE)
    assert describable(poses).all()
    assert np.allclose(widths, rects[:, 2] * depth / K[0, 0])
    back = pose_to_rect(poses, widths, K)
    assert np.allclose(back[:, [0, 1, 2, 4]], rects[:, [0, 1, 2, 4]], atol=1e-7)


def test_theta_is_measured_towards_image_down():
    poses, _ = rect_to_pose(np.array([[208, 208, 50, 10, 0.0], [208, 208, 50, 10, 90.0], [208, 208, 50, 10, 30.0]]), np.ones(3), K)
    assert np.allclose(poses[0, :3, 0], [1, 0, 0])
    assert np.allclose(np.abs(poses[1, :3, 0]), [0, 1, 0])
    assert poses[2, 1, 0] > 0  # +theta turns the closing axis towards camera +y (image down)


def test_tilted_pose_is_not_describable():
    poses, widths = rect_to_pose(np.array([[100, 300, 40, 10, 10.0]]), np.array([0.7]), K)
    tilt = np.eye(4)
    tilt[:3, :3] = [[1, 0, 0], [0, np.cos(0.2), -np.sin(0.2)], [0, np.sin(0.2), np.cos(0.2)]]
    assert not describable(poses @ tilt).any()
