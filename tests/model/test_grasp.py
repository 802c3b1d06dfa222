import numpy as np

from model.grasp import MAX_WIDTH, denormalize_width, normalize_width, poses_to_vectors, vectors_to_poses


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
