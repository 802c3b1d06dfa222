import numpy as np
import trimesh

from annotate.synth.scene_layout import sample_layout


def test_layouts_hold_distractors_in_a_third_and_never_interpenetrate():
    rng = np.random.default_rng(11)
    layouts = [sample_layout(rng) for _ in range(36)]
    assert np.mean([lay.has_distractor for lay in layouts]) >= 1 / 3
    for lay in layouts:
        assert 2 <= len(lay.objects) <= 6
        manager = trimesh.collision.CollisionManager()
        for k, placed in enumerate(lay.objects):
            manager.add_object(str(k), placed.obj.mesh, transform=placed.pose)
        assert not manager.in_collision_internal()
        for placed in lay.objects:  # resting on the table top (z = 0)
            lowest = (placed.obj.mesh.vertices @ placed.pose[:3, :3].T + placed.pose[:3, 3])[:, 2].min()
            assert abs(lowest) < 1e-6
        if lay.has_distractor:
            a, b = lay.objects[0].obj, lay.objects[1].obj
            assert a.category == b.category and (a.colour != b.colour or abs(a.size - b.size) >= 0.5)
