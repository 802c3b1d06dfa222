import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from model.geometry.se3 import exp_se3, log_se3


def test_round_trip_on_real_poses(sample_grasps):
    poses = np.concatenate([p for _, p, _ in sample_grasps])
    assert poses.shape[0] == 8060
    xi = log_se3(poses)
    assert np.abs(exp_se3(xi) - poses).max() < 1e-6
    assert np.abs(log_se3(exp_se3(xi)) - xi).max() < 1e-6


def test_rotation_part_is_the_rotation_vector():
    rng = np.random.default_rng(0)
    rot = Rotation.random(500, random_state=1)
    xi = np.concatenate([rot.as_rotvec(), rng.normal(size=(500, 3))], 1)
    mats = exp_se3(xi)
    np.testing.assert_allclose(mats[:, :3, :3], rot.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(log_se3(mats), xi, atol=1e-10)


def test_translation_uses_v_inverse():
    # A quarter turn about z with u = (1, 0, 0): t = V u, V = I + B W + C W^2.
    theta = np.pi / 2
    w = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]], float) * theta
    v = np.eye(3) + (1 - np.cos(theta)) / theta**2 * w + (theta - np.sin(theta)) / theta**3 * (w @ w)
    mat = exp_se3(np.array([0, 0, theta, 1.0, 0, 0]))
    np.testing.assert_allclose(mat[:3, 3], v @ [1, 0, 0], atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 1e-12, 1e-8, 1e-5, 1e-3, np.pi - 1e-3, np.pi - 1e-7, np.pi - 1e-10, np.pi])
def test_stable_near_zero_and_pi(theta):
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    xi = np.concatenate([axes * theta, rng.normal(size=(200, 3))], 1)
    mats = exp_se3(xi)
    back = log_se3(mats)
    assert np.isfinite(back).all()
    assert np.abs(exp_se3(back) - mats).max() < 1e-9
    if theta < np.pi - 1e-6:  # at pi the axis sign is ambiguous; the transform is what must survive
        assert np.abs(back - xi).max() < 1e-6


def test_torch_and_numpy_agree_and_batch_shapes():
    rng = np.random.default_rng(1)
    xi = rng.normal(size=(4, 5, 6))
    mats = exp_se3(xi)
    assert mats.shape == (4, 5, 4, 4)
    t_mats = exp_se3(torch.from_numpy(xi))
    assert isinstance(t_mats, torch.Tensor)
    np.testing.assert_allclose(t_mats.numpy(), mats, atol=1e-12)
    np.testing.assert_allclose(log_se3(torch.from_numpy(mats)).numpy(), log_se3(mats), atol=1e-12)
    f32 = exp_se3(torch.from_numpy(xi).float())
    assert f32.dtype == torch.float32 and torch.isfinite(f32).all()
