import numpy as np
import pytest

from annotate.lift.lift_convention import back_project
from annotate.synth.render import FLOOR_LABEL, N_POINTS, TABLE_LABEL, Renderer, SceneGeometry
from annotate.synth.scene_layout import sample_layout


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(11)
    layout = sample_layout(rng)
    renderer = Renderer(SceneGeometry.from_layout(layout))
    return layout, renderer, renderer.point_cloud(rng)


def test_point_cloud_format_and_camera_geometry(scene):
    layout, _, cloud = scene
    pts = cloud.points
    assert pts.shape == (N_POINTS, 6) and pts.dtype == np.float64
    assert np.isfinite(pts).all()
    assert (pts[:, 3:] >= 0).all() and (pts[:, 3:] <= 1).all()
    assert 0.25 < pts[:, 2].min() and np.median(pts[:, 2]) < 1.3  # a table seen from 0.4-1.0 m
    assert pts[:, 3:].std(0).max() > 0.01  # shading and colours vary


def test_labels_give_disjoint_object_masks(scene):
    layout, _, cloud = scene
    masks = np.stack([cloud.labels == i for i in range(len(layout.objects))])
    assert (masks.sum(0) <= 1).all()
    assert set(np.unique(cloud.labels)) <= set(range(len(layout.objects))) | {TABLE_LABEL, FLOOR_LABEL}
    assert (masks.sum(1) > 0).all()  # every object is in view


def test_objects_rest_on_table_without_interpenetration(scene):
    layout, _, _ = scene
    meshes = [p.world_mesh() for p in layout.objects]
    for m in meshes:
        assert abs(m.bounds[0, 2]) < 1e-6
    import trimesh

    manager = trimesh.collision.CollisionManager()
    for k, m in enumerate(meshes):
        manager.add_object(str(k), m)
    assert not manager.in_collision_internal()


def test_image_depth_and_back_projection_agree(scene):
    _, renderer, _ = scene
    rgb, depth, labels = renderer.image()
    assert rgb.shape == (416, 416, 3) and rgb.dtype == np.uint8
    assert depth.shape == (416, 416) and depth.dtype == np.float32 and labels.shape == (416, 416)
    # the depth map is camera z through pixel centres (c + 0.5, r + 0.5)
    r, c = 100, 250
    p = back_project(c + 0.5, r + 0.5, depth[r, c], renderer.geometry.K)
    z, _ = renderer.first_hit(np.array([c + 0.5]), np.array([r + 0.5]))
    assert np.isclose(p[2], z[0], atol=1e-6)
