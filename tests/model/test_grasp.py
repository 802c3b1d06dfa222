import numpy as np

from model.geometry.grasp import MAX_WIDTH, denormalize_width, normalize_width, poses_to_vectors, vectors_to_poses


def test_width_normalisation_maps_range_to_unit_interval():
    np.testing.assert_allclose(normalize_width(np.array([0.0, 0.101, 0.202])), [-1.0, 0.0, 1.0])
    w = np.linspace(0.001, MAX_WIDTH, 50)
    np.testing.assert_allclose(denormalize_width(normalize_width(w)), w)


def test_vectors_round_trip_on_real_grasps(sample_grasps):
    for _, poses, widths in sample_grasps:
        g = poses_to_vectors(poses, widths)
        assert g.shape == (len(widths), 7)
        assert np.all(np.abs(g[:, 6]) <= 1.0 + 1e-3)
        p2, w2 = vectors_to_poses(g)
        assert np.abs(p2 - poses).max() < 1e-6
        assert np.abs(w2 - widths).max() < 1e-12


def test_centred_representation_round_trips_and_is_rotation_independent():
    from model.geometry.grasp import CENTRE_Z, TRANSLATION_SCALE, centred_to_poses, poses_to_centred

    rng = np.random.default_rng(3)
    from scipy.spatial.transform import Rotation

    R = Rotation.random(50, random_state=4).as_matrix()
    poses = np.tile(np.eye(4), (50, 1, 1))
    poses[:, :3, :3] = R
    poses[:, :3, 3] = rng.uniform(-0.3, 0.3, (50, 3)) + [0, 0, 0.7]
    widths = rng.uniform(0.01, 0.2, 50)
    origin = np.array([0.0, 0.1, 0.65])
    v = poses_to_centred(poses, widths, origin)
    back, w = centred_to_poses(v, origin)
    assert np.allclose(back, poses, atol=1e-9) and np.allclose(w, widths)
    centre = poses[:, :3, 3] + CENTRE_Z * poses[:, :3, 2]
    assert np.allclose(v[:, 3:6], (centre - origin) * TRANSLATION_SCALE)
    spun = poses.copy()
    spun[:, :3, :2] *= -1  # the symmetric twin: same centre, other yaw
    assert np.allclose(poses_to_centred(spun, widths, origin)[:, 3:6], v[:, 3:6])
