import numpy as np
import pytest

from annotate.synth.objects import CATEGORIES, COLOURS, make_object


def test_enough_categories_and_colours():
    assert len(CATEGORIES) >= 12
    assert len(COLOURS) >= 8
    for cat in CATEGORIES.values():
        assert set(cat.colours) <= set(COLOURS)


@pytest.mark.parametrize("name", sorted(CATEGORIES))
def test_meshes_are_watertight_resting_and_sized(name):
    rng = np.random.default_rng(0)
    small, large = make_object(name, rng, size=0.0), make_object(name, rng, size=1.0)
    for obj in (small, large):
        assert obj.mesh.is_watertight and obj.mesh.volume > 0
        assert abs(obj.mesh.bounds[0, 2]) < 1e-9  # rests on z = 0
        ext = obj.mesh.extents
        assert 0.01 < ext.max() < 0.35  # real-world, table-top sizes
        assert obj.colour in CATEGORIES[name].colours
    assert large.mesh.volume > small.mesh.volume


def test_same_seed_same_object():
    a = make_object("mug", np.random.default_rng(3))
    b = make_object("mug", np.random.default_rng(3))
    assert a.colour == b.colour and np.array_equal(a.mesh.vertices, b.mesh.vertices)
