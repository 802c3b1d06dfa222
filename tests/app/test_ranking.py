import numpy as np

from app.ranking import GraspChecks, rank, support


def test_support_counts_neighbours_within_the_coverage_radius():
    v = np.zeros((4, 7))
    v[3, 0] = 5.0  # an outlier
    assert support(v).tolist() == [2, 2, 2, 0]


def test_rank_puts_collision_free_first_then_on_target_then_dense():
    v = np.zeros((5, 7))
    v[4, 0] = 9.0  # alone
    collides = np.array([True, False, False, False, False])
    on_target = np.array([True, False, True, True, True])
    order, sup = rank(v, GraspChecks(collides, on_target, ~on_target))
    assert order[-1] == 0, "a colliding grasp ranks last even on the target"
    assert set(order[:3]) == {2, 3}.union({4}) and order[2] == 4, "denser agreement ranks first among equals"
    assert order[3] == 1
    assert GraspChecks(collides, on_target, ~on_target).label(1) == "other object"


def test_without_masks_the_label_says_free_or_collision():
    checks = GraspChecks(np.array([False, True]))
    assert [checks.label(0), checks.label(1)] == ["free", "collision"]
