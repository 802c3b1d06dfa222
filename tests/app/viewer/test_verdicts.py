import numpy as np

from app.viewer.verdicts import GraspVerdicts


def test_labels_put_the_checks_before_the_scoring():
    collides = np.array([True, False, False, False, False])
    on_target = np.array([True, False, True, False, True])
    on_other = np.array([False, True, False, False, False])
    holds = np.array([True, True, True, True, False])
    checks = GraspVerdicts(collides, on_target, on_other, holds)
    assert [checks.label(i) for i in range(5)] == ["collision", "other object", "target", "elsewhere", "empty"]


def test_without_masks_the_label_says_free_or_collision():
    checks = GraspVerdicts(np.array([False, True]))
    assert [checks.label(0), checks.label(1)] == ["free", "collision"]
