import itertools

import numpy as np
import pytest
from trimesh.ray.ray_triangle import RayMeshIntersector

from model.errors import InputError
from model.geometry.grasp import poses_to_vectors
from model.geometry.gripper import gripper_prisms
from model.evaluation.metrics import collision_free_rate, confusion_rate, coverage_rate, earth_movers_distance, target_rate


@pytest.fixture(scope="module")
def real_sets(sample_grasps):
    return [poses_to_vectors(p, w) for _, p, w in sample_grasps]


def _textbook_cr(gt, pred, thr=0.4):
    covered = 0
    for g in gt:
        best = min(np.sqrt(sum((a - b) ** 2 for a, b in zip(g, p))) for p in pred)
        covered += best <= thr
    return covered / len(gt)


def _textbook_emd(gt, pred):
    small, large = (gt, pred) if len(gt) <= len(pred) else (pred, gt)
    best = np.inf
    for perm in itertools.permutations(range(len(large)), len(small)):
        best = min(best, np.mean([np.linalg.norm(small[i] - large[j]) for i, j in enumerate(perm)]))
    return best


def test_coverage_matches_textbook_on_real_grasp_sets(real_sets):
    for gt, pred in zip(real_sets[:10], real_sets[10:20]):
        perturbed = gt[::3] + np.random.default_rng(0).normal(scale=0.15, size=gt[::3].shape)
        assert coverage_rate(gt, perturbed) == pytest.approx(_textbook_cr(gt, perturbed))
        assert coverage_rate(gt, pred) == pytest.approx(_textbook_cr(gt, pred))
    assert coverage_rate(real_sets[0], real_sets[0]) == 1.0


def test_emd_matches_brute_force_assignment_on_real_grasps(real_sets):
    rng = np.random.default_rng(1)
    for k in range(6):
        gt = real_sets[k][rng.choice(len(real_sets[k]), 5, replace=False)]
        pred = real_sets[k + 6][rng.choice(len(real_sets[k + 6]), 7, replace=False)]
        assert earth_movers_distance(gt, pred) == pytest.approx(_textbook_emd(gt, pred))
        assert earth_movers_distance(pred, gt) == pytest.approx(_textbook_emd(pred, gt))
    assert earth_movers_distance(real_sets[0], real_sets[0]) == pytest.approx(0.0, abs=1e-12)


def _textbook_inside_marker(points, pose, width):
    # trimesh's contains, prism by prism, in exact float64 rays; the marker holds a point with odd parity
    hits = [RayMeshIntersector(p.apply_transform(pose)).contains_points(points) for p in gripper_prisms(width)]
    return np.sum(hits, axis=0) % 2 == 1


def _scene_with_real_grasps(sample_points, sample_grasps):
    points = sample_points[0][:, :3]
    _, poses, widths = sample_grasps[0]
    poses = poses[:48].copy()
    # bring the real grasp set onto the real cloud: fingertips' centre onto cloud points
    tips = poses[:, :3, 3] + 0.16 * poses[:, :3, 2]
    rng = np.random.default_rng(0)
    poses[:, :3, 3] += points[rng.integers(0, len(points), len(poses))] - tips
    return points, poses, widths[:48]


def test_collision_free_rate_matches_textbook(sample_points, sample_grasps):
    points, poses, widths = _scene_with_real_grasps(sample_points, sample_grasps)
    collide = [_textbook_inside_marker(points, poses[m], widths[m]).any() for m in range(len(poses))]
    expected = 1 - np.mean(collide)
    assert 0 < expected < 1
    assert collision_free_rate(points, poses, widths) == pytest.approx(expected)
    assert collision_free_rate(np.c_[points, np.zeros_like(points)], poses, widths) == pytest.approx(expected)


def _textbook_holds(points, pose, width):
    q = (points - pose[:3, 3]) @ pose[:3, :3]
    s = width / 0.14
    return (np.abs(q[:, 0]) < 0.071 * s) & (np.abs(q[:, 1]) < 0.01) & (q[:, 2] > 0.1155) & (q[:, 2] < 0.196)


def test_target_and_confusion_rates_match_textbook(sample_points, sample_grasps):
    points, poses, widths = _scene_with_real_grasps(sample_points, sample_grasps)
    # three "objects": slabs of the cloud by x
    x = points[:, 0]
    masks = np.stack([x < np.quantile(x, 0.3), (x >= np.quantile(x, 0.3)) & (x < np.quantile(x, 0.6)), x >= np.quantile(x, 0.6)])
    for target in range(3):
        on_t = on_other_only = 0
        for m in range(len(poses)):
            held = _textbook_holds(points, poses[m], widths[m])
            t_hit = held[masks[target]].any()
            o_hit = any(held[masks[k]].any() for k in range(3) if k != target)
            on_t += t_hit
            on_other_only += o_hit and not t_hit
        assert target_rate(points, masks[target], poses, widths) == pytest.approx(on_t / len(poses))
        assert confusion_rate(points, masks, target, poses, widths) == pytest.approx(on_other_only / len(poses))


def test_empty_and_nan_inputs_raise():
    g = np.zeros((3, 7))
    with pytest.raises(InputError, match="pred is empty"):
        coverage_rate(g, np.zeros((0, 7)))
    with pytest.raises(InputError, match="NaN"):
        earth_movers_distance(g, np.full((2, 7), np.nan))
    with pytest.raises(InputError, match=r"\(N, 7\)"):
        coverage_rate(np.zeros((3, 6)), g)
    pts = np.zeros((10, 3))
    with pytest.raises(InputError, match="poses"):
        collision_free_rate(pts, np.zeros((0, 4, 4)), np.zeros(0))
    with pytest.raises(InputError, match="points"):
        target_rate(np.zeros((0, 3)), np.zeros(0, bool), np.eye(4)[None], [0.1])
    with pytest.raises(InputError, match="mask has 9 entries"):
        target_rate(pts, np.zeros(9, bool), np.eye(4)[None], np.array([0.1]))
    with pytest.raises(InputError, match="target 5"):
        confusion_rate(pts, np.zeros((2, 10), bool), 5, np.eye(4)[None], np.array([0.1]))


def test_a_canonical_copy_of_real_labels_is_fully_covered_twin_aware(sample_grasps):
    from model.geometry.grasp import canonical_poses
    from model.evaluation.metrics import coverage_rate_twin, earth_movers_distance_twin

    some_flipped = 0
    for _, poses, widths in sample_grasps[:12]:
        gt = poses_to_vectors(poses, widths)
        copy = poses_to_vectors(canonical_poses(poses), widths)
        assert coverage_rate_twin(gt, copy) == 1.0
        assert earth_movers_distance_twin(gt, copy) == pytest.approx(0.0, abs=1e-9)
        assert coverage_rate(gt, copy) == pytest.approx(_textbook_cr(gt, copy)), "the reference CR is unchanged"
        some_flipped += coverage_rate(gt, copy) < 1.0
    assert some_flipped, "the stored labels hold either twin: the reference CR misses the flipped ones"


def test_twin_distance_by_hand():
    from model.geometry.grasp import twin_poses
    from model.evaluation.metrics import twin_distances

    pose = np.eye(4)
    pose[:3, 3] = [0.05, -0.02, 0.6]
    a = poses_to_vectors(pose[None], np.array([0.08]))
    b = poses_to_vectors(twin_poses(pose[None]), np.array([0.08]))
    assert np.linalg.norm(a - b) > 1.0, "the twin is far away in the 7-D space"
    assert twin_distances(a, b)[0, 0] == pytest.approx(0.0, abs=1e-9)
    c = a.copy()
    c[0, 6] += 0.1  # only the width differs
    assert twin_distances(a, c)[0, 0] == pytest.approx(0.1)


def test_success_and_collision_breakdown_on_hand_placed_grippers():
    from model.evaluation.metrics import collision_breakdown, grasp_success, success_rate

    # a 2 cm cube of points (object 0) at 0.6 m, another cube (object 1) 0.3 m to the side, a table plane below
    g = np.linspace(-0.01, 0.01, 5)
    cube = np.stack(np.meshgrid(g, g, g), -1).reshape(-1, 3)
    obj0, obj1 = cube + [0, 0, 0.6], cube + [0.3, 0, 0.6]
    table = np.c_[np.linspace(-0.4, 0.4, 40), np.full(40, 0.05), np.full(40, 0.75)]
    points = np.concatenate([obj0, obj1, table])
    masks = {0: np.r_[np.ones(125), np.zeros(165)].astype(bool), 1: np.r_[np.zeros(125), np.ones(125), np.zeros(40)].astype(bool)}

    def at(centre):  # approach along +z, closing along x: the closing volume's middle at `centre`
        pose = np.eye(4)
        pose[:3, 3] = np.asarray(centre) - [0, 0, 0.155]
        return pose

    poses = np.stack([at([0, 0, 0.6]), at([0.3, 0, 0.6]), at([0, 0, 0.63]), at([0.0, 0.2, 0.6])])
    widths = np.array([0.08, 0.08, 0.08, 0.08])
    # 0: around object 0; 1: around object 1; 2: pushed 3 cm deeper, the bar hits object 0; 3: empty air
    ok = grasp_success(points, masks, 0, poses, widths)
    assert ok.tolist() == [True, False, False, False]
    assert success_rate(points, masks, 0, poses, widths) == 0.25
    b = collision_breakdown(points, masks, 0, poses, widths)
    assert b["any"] == 0.25 and b["target"] == 0.25 and b["other"] == 0.0 and b["background"] == 0.0
    assert b["bar"] == 0.25 and b["fingers"] == 0.0 and b["stem"] == 0.0


def test_mask_iou():
    from model.evaluation.metrics import mask_iou

    a = np.array([1, 1, 0, 0, 1], bool)
    assert mask_iou(a, a) == 1.0
    assert mask_iou(a, np.array([1, 0, 0, 1, 0], bool)) == pytest.approx(1 / 4)
    assert mask_iou(np.zeros(3, bool), np.zeros(3, bool)) == 1.0
    with pytest.raises(InputError):
        mask_iou(a, a[:3])
