import os
import pickle

import numpy as np
import pytest
import torch

from annotate.lift import ga2d_io
from model.errors import DatasetError, LGrasp6DError, UnsafePickleError


def _write(root):
    rng = np.random.default_rng(0)
    ga2d_io.write_image(root, "img-a", rng.integers(0, 255, (416, 416, 3), dtype=np.uint8))
    ga2d_io.write_depth(root, "img-a", rng.uniform(0.4, 1.0, (416, 416)))
    ga2d_io.write_mask(root, "img-a", 0, rng.random((416, 416)) > 0.5)
    ga2d_io.write_rects(root, "img-a", 0, [[1.0, 10.0, 20.0, 30.0, 8.0, 45.0]])
    ga2d_io.write_prompts(root, "img-a", ["Give me the red mug"])
    ga2d_io.write_truth(root, "img-a", 0, np.eye(4)[None], np.array([0.05]))


def test_round_trip(tmp_path):
    _write(tmp_path)
    ds = ga2d_io.GA2DDataset(tmp_path)
    assert ds.scene_ids() == ["img-a"]
    s = ds.load_scene("img-a")
    assert s.image.shape == (416, 416, 3) and s.depth.dtype == np.float32
    assert s.masks[0].dtype == bool
    assert np.allclose(s.rects[0], [[1, 10, 20, 30, 8, 45]])
    assert s.prompts == ["Give me the red mug"]
    assert np.allclose(s.truth[0].poses, np.eye(4)) and np.allclose(s.truth[0].widths, 0.05)
    rows = torch.load(tmp_path / "grasp_label_positive" / "img-a_0.pt", weights_only=True)
    assert rows.dtype == torch.float32 and rows.shape == (1, 6)


def test_rect_bytes_are_deterministic(tmp_path):
    a = ga2d_io.write_rects(tmp_path / "a", "s", 0, np.ones((3, 6))).read_bytes()
    b = ga2d_io.write_rects(tmp_path / "b", "s", 0, np.ones((3, 6))).read_bytes()
    assert a == b


class _Evil:
    """Unpickling this runs ``touch marker``: the marker file is the observable sign that code ran."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_unsafe_files_are_refused(tmp_path):
    _write(tmp_path)
    pt_marker, pkl_marker = tmp_path / "pwned-by-pt", tmp_path / "pwned-by-pkl"
    torch.save({"x": _Evil(str(pt_marker))}, tmp_path / "grasp_label_positive" / "img-a_1.pt")
    (tmp_path / "prompt" / "img-a.pkl").write_bytes(pickle.dumps(_Evil(str(pkl_marker))))
    ds = ga2d_io.GA2DDataset(tmp_path)
    with pytest.raises(DatasetError) as pt_error:
        ds.load_rects("img-a", 1)
    with pytest.raises(DatasetError) as pkl_error:
        ds.load_prompts("img-a")
    assert not pt_marker.exists(), "reading the .pt ran its payload (unsafe torch.load)"
    assert not pkl_marker.exists(), "reading the .pkl ran its payload (unsafe pickle.load)"
    # refused for being unsafe, not merely for holding the wrong kind of value afterwards
    assert pt_error.match(r"img-a_1\.pt: not a plain tensor file")
    assert pkl_error.type is UnsafePickleError and pkl_error.match(r"img-a\.pkl: refused pickle global (posix|os)\.system")


def test_grasp_anything_prompt_tuple_is_read(tmp_path):
    from model.io import safe_pickle

    (tmp_path / "prompt").mkdir()
    (tmp_path / "prompt" / "x.pkl").write_bytes(safe_pickle.dumps(("a kitchen table", ["the mug", "the bowl"])))
    assert ga2d_io.GA2DDataset(tmp_path).load_prompts("x") == ["the mug", "the bowl"]


def test_ids_that_break_object_parsing_are_refused(tmp_path):
    with pytest.raises(LGrasp6DError):
        ga2d_io.write_depth(tmp_path, "scene_3", np.zeros((2, 2)))
