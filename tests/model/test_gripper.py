import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation
from trimesh.ray.ray_triangle import RayMeshIntersector

from model.errors import InputError
from model.geometry.gripper import (
    FINGER_TIP,
    HALF_SPAN,
    STEM_TOP,
    gripper_collides,
    gripper_mesh,
    points_in_closing_volume,
    points_in_gripper,
)
from model.geometry.gripper import gripper_prisms

def _trimesh_reference(width: float, pose: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """trimesh's answers: contains on the concatenated marker mesh, and the exact-arithmetic value of
    that same ray-parity test, i.e. the parity of contains on each (convex, closed) prism alone."""
    mesh = gripper_mesh(width, pose)
    whole = RayMeshIntersector(mesh).contains_points(points)  # float64 rays (embree's are float32)
    per_prism = [RayMeshIntersector(p.apply_transform(pose)).contains_points(points) for p in gripper_prisms(width)]
    return whole, np.sum(per_prism, axis=0) % 2 == 1


def _near_surface(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    near = np.zeros(len(points), dtype=bool)
    if len(points):
        near[:] = trimesh.proximity.closest_point(mesh, points)[1] < 1e-6
    return near


# Below ~0.02 m the fingers overlap the stem and each other, where trimesh's ray test on the whole
# mesh disagrees with itself from one ray direction to the next; the per-prism parity stays exact.
@pytest.mark.parametrize("width", [0.01, 0.03, 0.05, 0.14, 0.2021])
def test_reference_rule_matches_trimesh_contains_in_grasp_frame(width):
    rng = np.random.default_rng(int(width * 1e4))
    half = HALF_SPAN * width / 0.14 + 0.007
    pts = rng.uniform([-half, -0.007, -0.007], [half, 0.007, FINGER_TIP + 0.007], (40000, 3))
    ours = points_in_gripper(pts, np.eye(4)[None], [width])[0]
    assert 0.02 < ours.mean() < 0.98  # the sample straddles the surface
    whole, parity = _trimesh_reference(width, np.eye(4), pts)
    differ = ours != parity
    assert _near_surface(gripper_mesh(width), pts[differ]).all()
    if width >= 0.03:
        assert (ours == whole).mean() > 0.999  # the rest are trimesh's own ray artefacts at the joints


def test_reference_rule_matches_trimesh_for_posed_grippers_on_real_points(sample_points):
    cloud = sample_points[0][:, :3]
    rng = np.random.default_rng(0)
    poses = np.tile(np.eye(4), (16, 1, 1))
    poses[:, :3, :3] = Rotation.random(16, random_state=2).as_matrix()
    anchor = cloud[rng.integers(0, len(cloud), 16)]
    poses[:, :3, 3] = anchor - poses[:, :3, 2] * 0.15  # fingers around a real surface point
    widths = rng.uniform(0.02, 0.2, 16)
    ours = points_in_gripper(cloud, poses, widths)
    assert ours.any()
    for m in range(16):
        whole, parity = _trimesh_reference(widths[m], poses[m], cloud)
        differ = ours[m] != parity
        assert _near_surface(gripper_mesh(widths[m], poses[m]), cloud[differ]).all()
        assert (ours[m] == whole).mean() > 0.999


def test_parity_at_the_joints_and_union_rule():
    # (0, 0, 0.113) lies in both the palm stem and the cross bar: the mesh's ray parity calls it outside.
    joint = np.array([[0.0, 0.0, STEM_TOP - 0.0025]])
    assert not points_in_gripper(joint, np.eye(4)[None], [0.14])[0, 0]
    assert points_in_gripper(joint, np.eye(4)[None], [0.14], rule="union")[0, 0]
    stem = np.array([[0.0, 0.0, 0.05]])
    assert points_in_gripper(stem, np.eye(4)[None], [0.14])[0, 0]


def test_collides_and_closing_volume_follow_the_pose():
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    pose[:3, 3] = [0.1, 0.2, 0.3]
    width = 0.1
    local = np.array([[0.0, 0.0, 0.15], [0.0, 0.0, 0.05], [0.3, 0.0, 0.15], [0.0, 0.009, 0.17], [0.0, 0.011, 0.17]])
    world = local @ pose[:3, :3].T + pose[:3, 3]
    inside = points_in_closing_volume(world, pose[None], [width])[0]
    assert inside.tolist() == [True, False, False, True, False]
    assert gripper_collides(world, pose[None], [width]).tolist() == [True]  # the stem point
    assert not gripper_collides(world[[0, 2]], pose[None], [width])[0]


def test_closing_volume_equals_direct_box_test():
    rng = np.random.default_rng(7)
    poses = np.tile(np.eye(4), (8, 1, 1))
    poses[:, :3, :3] = Rotation.random(8, random_state=3).as_matrix()
    poses[:, :3, 3] = rng.normal(scale=0.05, size=(8, 3))
    widths = rng.uniform(0.01, 0.2, 8)
    pts = rng.normal(scale=0.15, size=(20000, 3))
    ours = points_in_closing_volume(pts, poses, widths)
    for m in range(8):
        q = (pts - poses[m, :3, 3]) @ poses[m, :3, :3]
        box = (np.abs(q[:, 0]) < 0.071 * widths[m] / 0.14) & (np.abs(q[:, 1]) < 0.01) & (q[:, 2] > 0.1155) & (q[:, 2] < 0.196)
        np.testing.assert_array_equal(ours[m], box)


def test_bad_input_is_a_clear_error():
    with pytest.raises(InputError, match="points"):
        points_in_gripper(np.zeros((5, 2)), np.eye(4)[None], [0.1])
    with pytest.raises(InputError, match="widths"):
        points_in_gripper(np.zeros((5, 3)), np.eye(4)[None], [0.1, 0.2])
    with pytest.raises(InputError, match="NaN"):
        points_in_gripper(np.full((5, 3), np.nan), np.eye(4)[None], [0.1])
    assert points_in_gripper(np.zeros((5, 3)), np.zeros((0, 4, 4)), []).shape == (0, 5)


def test_mesh_is_four_closed_hexagonal_prisms():
    mesh = gripper_mesh(0.14)
    assert len(mesh.faces) == 4 * 24
    assert mesh.is_watertight
    np.testing.assert_allclose(mesh.bounds, [[-0.076, -0.005, 0.0], [0.076, 0.005, FINGER_TIP]], atol=1e-3)
