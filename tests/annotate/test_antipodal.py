import numpy as np
import pytest
import trimesh

from annotate.synth.antipodal import MAX_APPROACH_DEG, MU, antipodal_pairs, sample_object_grasps
from annotate.lift.grasp_checks import GraspChecker, points_in_palm, surface_samples
from annotate.synth.objects import make_object
from annotate.synth.render import Renderer, SceneGeometry
from annotate.synth.scene_layout import Layout, place_objects, sample_camera
from annotate.lift.lift_convention import intrinsics
from model.geometry.grasp import MAX_WIDTH
from model.geometry.gripper import gripper_collides, points_in_closing_volume, points_in_gripper


@pytest.fixture(scope="module")
def two_objects():
    """A can and a box on the table, the scene points, and a checker."""
    rng = np.random.default_rng(5)
    K = intrinsics()
    camera = sample_camera(rng)
    placed = place_objects([make_object("can", rng), make_object("box", rng, size=0.3)], camera, K, rng)
    assert len(placed) == 2
    geometry = SceneGeometry.from_layout(Layout(placed, (0.7, 0.6, 0.5), camera, K, False))
    cloud = Renderer(geometry).point_cloud(rng)
    samples = np.concatenate([surface_samples(m, rng) for m in geometry.meshes])
    checker = GraspChecker(cloud.points, cloud.labels, samples, *geometry.table_plane())
    return geometry, cloud, checker


def test_contact_pairs_are_antipodal():
    mesh = trimesh.creation.box(extents=(0.06, 0.04, 0.05))
    p1, p2 = antipodal_pairs(mesh, 300, np.random.default_rng(0))
    assert len(p1) > 100
    axis = (p2 - p1) / np.linalg.norm(p2 - p1, axis=1, keepdims=True)
    _, _, f1 = trimesh.proximity.closest_point(mesh, p1)
    _, _, f2 = trimesh.proximity.closest_point(mesh, p2)
    cone = np.cos(np.arctan(MU)) - 1e-6
    assert (np.einsum("ij,ij->i", -mesh.face_normals[f1], axis) >= cone).all()
    assert (np.einsum("ij,ij->i", mesh.face_normals[f2], axis) >= cone).all()


def test_object_grasps_are_free_and_hold_their_object(two_objects):
    geometry, cloud, checker = two_objects
    for i, mesh in enumerate(geometry.meshes):
        poses, widths = sample_object_grasps(i, mesh, checker, np.random.default_rng(i))
        assert 50 <= len(widths) <= 400
        assert (widths > 0).all() and (widths <= MAX_WIDTH).all()
        assert not gripper_collides(cloud.points, poses, widths).any()  # reference rule
        assert not points_in_gripper(checker.solid, poses, widths, rule="union").any()
        assert not points_in_palm(checker.solid, poses, widths).any()
        inside = points_in_closing_volume(cloud.points, poses, widths)
        assert inside[:, cloud.labels == i].any(1).all()
        assert not inside[:, (cloud.labels >= 0) & (cloud.labels != i)].any()
        approach = np.degrees(np.arccos(np.clip(poses[:, 2, 2], -1, 1)))
        assert approach.max() <= MAX_APPROACH_DEG + 1e-6 and np.median(approach) < 30
        # grippers stay above the table: fingertips are on the camera side of its plane
        normal, offset = geometry.table_plane()
        tips = poses[:, :3, 3] + 0.196 * poses[:, :3, 2]
        assert (tips @ normal - offset > 0).all()


def test_same_generator_same_grasps(two_objects):
    geometry, _, checker = two_objects
    a = sample_object_grasps(0, geometry.meshes[0], checker, np.random.default_rng(9))
    b = sample_object_grasps(0, geometry.meshes[0], checker, np.random.default_rng(9))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
