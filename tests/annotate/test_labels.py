"""Label mode's pure logic: selection geometry, growing a rough box to the object, the label set and its undo,
and saving a scene's masks and prompts as one set (a save stopped at any step leaves the old or the new set)."""

from __future__ import annotations

import inspect
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from annotate.labels import label_files as L
from annotate.labels.labels import LabelError, LabelSet, clean_selection, grow_selection, label_by_boxes, project, select_in_image_box, point_on_ray, select_in_rect, spread_labels
from model.geometry.plane import support_plane
from annotate.labels.label_files import JOURNAL, load_labels, read_manifest, recover_labels, save_labels
from model.errors import DatasetError
from model.io.ga6d_io import Dataset

REPO = Path(__file__).resolve().parents[2]
TAN = np.tan(np.radians(27.5))


def _rot_x(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _image_box(points: np.ndarray, pad: float = 0.15) -> tuple[float, float, float, float]:
    """A rough box: the points' image bounding box grown by ``pad`` of its size (and half a percent) each side."""
    uv, _ = project(points[:, :3], np.eye(4), np.radians(55.0), 1.0)
    lo, hi = uv.min(0), uv.max(0)
    margin = pad * (hi - lo) + 0.005
    return (*(lo - margin), *(hi + margin))


# ------------------------------------------------------------------------------ selection
def test_image_box_selection_follows_the_55_degree_camera():
    pts = np.array([[0, 0, 1.0], [TAN * 0.99, 0, 1.0], [0, TAN * 0.99, 2.0 * 0.5], [-0.1, -0.1, 1.0], [0, 0, -1.0]])
    assert select_in_image_box(pts, (0.45, 0.45, 0.55, 0.55)).tolist() == [True, False, False, False, False]
    right_edge = select_in_image_box(pts, (0.98, 0.45, 1.0, 0.55))
    assert right_edge.tolist() == [False, True, False, False, False], "x right is u up to 1 at the half field of view"
    assert select_in_image_box(pts, (0.45, 0.98, 0.55, 1.0)).tolist() == [False, False, True, False, False], "y down is v down"
    assert not select_in_image_box(pts, (0, 0, 1, 1))[4], "points behind the camera are never selected"
    upper_left = 0.5 - 0.5 * 0.1 / TAN
    assert select_in_image_box(pts, (upper_left - 0.01, upper_left - 0.01, upper_left + 0.01, upper_left + 0.01))[3]


def test_a_viewer_camera_selects_what_the_same_box_does_in_its_own_frame():
    rng = np.random.default_rng(0)
    cam_pts = np.column_stack([rng.uniform(-0.4, 0.4, 500), rng.uniform(-0.4, 0.4, 500), rng.uniform(0.4, 1.2, 500)])
    R, t = _rot_x(-90) @ _rot_x(20), np.array([0.1, -0.3, 0.5])  # any camera pose in a z-up world
    world = cam_pts @ R.T + t
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    box = (0.3, 0.2, 0.7, 0.6)
    # by hand, in the camera's own frame (x right, y down): u, v in 0..1 across the 40 degree square image
    u = 0.5 + 0.5 * cam_pts[:, 0] / (cam_pts[:, 2] * np.tan(np.radians(20.0)))
    v = 0.5 + 0.5 * cam_pts[:, 1] / (cam_pts[:, 2] * np.tan(np.radians(20.0)))
    expected = (u >= box[0]) & (u <= box[2]) & (v >= box[1]) & (v <= box[3])
    assert expected.sum() > 30 and (~expected).sum() > 30
    assert np.array_equal(select_in_image_box(cam_pts, box, fov_deg=40.0), expected)
    got = select_in_rect(world, T, np.radians(40.0), 1.0, box[:2], box[2:])
    assert np.array_equal(got, expected)
    assert np.array_equal(select_in_rect(world, T, np.radians(40.0), 1.0, box[2:], box[:2]), expected), "corner order"
    wide = select_in_rect(world, T, np.radians(40.0), 2.0, (0.5, 0.0), (1.0, 1.0))  # aspect 2: x spans twice the tangent
    x_ndc = cam_pts[:, 0] / cam_pts[:, 2] / (np.tan(np.radians(20.0)) * 2.0)
    y_ndc = cam_pts[:, 1] / cam_pts[:, 2] / np.tan(np.radians(20.0))
    assert np.array_equal(wide, (x_ndc >= 0) & (x_ndc <= 1) & (np.abs(y_ndc) <= 1))


# ----------------------------------------------------------------------------- refinement
@pytest.fixture(scope="module")
def demo():
    ds = Dataset(REPO / "scenes")
    return [ds.load_scene(s) for s in ds.scene_ids()]


def test_growing_a_rough_box_gives_the_object_and_not_the_table(demo):
    ious = []
    for scene in demo:
        pts, plane = scene.points, support_plane(scene.points)
        background = ~np.any(list(scene.masks.values()), axis=0)
        for i, truth in scene.masks.items():
            seed = select_in_image_box(pts, _image_box(pts[truth]))
            assert (seed & background).sum() > truth.sum() * 0.2, "the rough box holds plenty of table"
            grown = grow_selection(pts, seed, plane=plane)
            ious.append((grown & truth).sum() / (grown | truth).sum())
            assert (grown & background).sum() <= 0.05 * truth.sum(), f"{scene.id} object {i}: table taken"
    assert min(ious) > 0.8, sorted(ious)[:5]


def test_clean_keeps_the_largest_part_off_the_table_and_grow_respects_max_points(demo):
    scene = demo[0]
    pts, truth = scene.points, scene.masks[5]
    seed = select_in_image_box(pts, _image_box(pts[truth], pad=0.0))
    cleaned = clean_selection(pts, seed)
    background = ~np.any(list(scene.masks.values()), axis=0)
    assert cleaned.sum() > 0.5 * truth.sum() and (cleaned & background).sum() <= 0.05 * cleaned.sum()
    assert (cleaned & ~seed).sum() == 0, "cleaning only shrinks"
    assert grow_selection(pts, seed, max_points=40).sum() == 40
    assert not grow_selection(pts, np.zeros(len(pts), bool)).any()
    assert support_plane(np.random.default_rng(0).normal(size=(300, 3))) is None, "no plane in a blob"


def test_label_by_boxes_labels_each_object_from_a_script(demo):
    scene = demo[1]
    boxes = [(_image_box(scene.points[m]), scene.prompts[i]) for i, m in scene.masks.items()]
    out = label_by_boxes(scene.points, boxes)
    assert out.prompts == scene.prompts
    for i, truth in scene.masks.items():
        got = out.owner == i
        assert (got & truth).sum() / (got | truth).sum() > 0.8
    assert [s["op"] for s in out.log] == ["add"] * len(boxes) and out.log[0]["box"] == [float(b) for b in boxes[0][0]]
    raw = label_by_boxes(scene.points, boxes[:1], refine="none")
    assert np.array_equal(raw.owner == 0, select_in_image_box(scene.points, boxes[0][0]))


# ------------------------------------------------------------------------------ the set
def _state(s: LabelSet):
    return s.owner.copy(), s.prompts


def test_every_edit_undoes_and_a_point_belongs_to_the_later_edit():
    s = LabelSet(10)
    a, b, c = np.zeros(10, bool), np.zeros(10, bool), np.zeros(10, bool)
    a[:4], b[3:7], c[6:] = True, True, True
    history = [_state(s)]
    assert s.add(a, "grasp the mug") == 0
    history.append(_state(s))
    assert s.add(b, "") == 1
    assert s.owner.tolist() == [0, 0, 0, 1, 1, 1, 1, -1, -1, -1], "the later object takes the shared point"
    history.append(_state(s))
    assert s.extend(0, c) == 4 and (s.owner == 0).sum() == 7
    history.append(_state(s))
    assert s.remove_points(0, a) == 3 and (s.owner[:3] == -1).all()
    history.append(_state(s))
    s.rename(1, "grasp the bowl")
    history.append(_state(s))
    s.delete(0)
    assert s.prompts == ["grasp the bowl"] and set(s.owner.tolist()) == {-1, 0}
    assert [e["op"] for e in s.log] == ["add", "add", "extend", "remove", "rename", "delete"]
    while s.undo():
        owner, prompts = history.pop()
        assert np.array_equal(s.owner, owner) and s.prompts == prompts
    assert not history[1:] and len(s) == 0 and not s.log
    with pytest.raises(LabelError):
        s.add(np.zeros(10, bool))
    with pytest.raises(LabelError):
        s.extend(3, a)
    with pytest.raises(LabelError):
        s.add(np.ones(9, bool))
    bounded = LabelSet(10, history=2)
    for _ in range(5):
        bounded.add(a)
    assert bounded.undo() and bounded.undo() and not bounded.undo() and len(bounded) == 3


def test_colours_and_the_shown_to_file_mapping():
    s = LabelSet.from_masks([np.array([1, 1, 0, 0], bool), np.array([0, 1, 1, 0], bool)], ["a"])
    assert s.owner.tolist() == [0, 1, 1, -1] and s.prompts == ["a", ""], "overlaps go to the later mask"
    rgb = s.colours(np.full((4, 3), 0.5))
    assert rgb[3].tolist() == [127, 127, 127] and rgb[0].tolist() != rgb[1].tolist()
    file_xyz = np.array([[0, 0, 1.0], [0.1, 0, 1], [0.2, 0, 1], [0.3, 0, 1], [0.105, 0, 1], [np.nan] * 3, [5, 5, 5]])
    rows = np.array([0, 1, 2, 3])
    spread = spread_labels(s, rows, file_xyz)
    assert spread.owner.tolist() == [0, 1, 1, -1, 1, -1, -1], "unshown rows take a near shown point's label"
    assert np.array_equal(spread.take(rows).owner, s.owner)


# ------------------------------------------------------------------------------ files
def _set(n: int, k: int, seed: int) -> LabelSet:
    rng = np.random.default_rng(seed)
    out = LabelSet(n)
    for i in range(k):
        out.add(rng.random(n) < 0.2, f"grasp object {i} of set {seed}")
    return out


def _on_disk(root: Path, scene: str):
    """What a plain dataset reader sees: the masks and prompts of ``scene``."""
    ds = Dataset(root)
    if scene not in ds:
        return None
    sc = ds.load_scene(scene)
    return [m.tolist() for _, m in sorted(sc.masks.items())], sc.prompts


def _as_files(s: LabelSet):
    return [m.tolist() for m in s.masks()], s.prompts


def test_save_load_round_trip_stale_masks_and_the_manifest(tmp_path):
    first = _set(50, 3, 1)
    paths = save_labels(tmp_path, "scene-a", first, manifest_entry={"tool": "test", "by": "me"})
    assert {p.name for p in paths} >= {"scene-a_0.npy", "scene-a_2.npy", "scene-a.pkl", "labels.json"}
    back = load_labels(tmp_path, "scene-a", 50)
    assert _as_files(back) == _as_files(first) == _on_disk(tmp_path, "scene-a")
    assert np.load(tmp_path / "pc_mask" / "scene-a_1.npy").dtype == np.uint8
    entry = read_manifest(tmp_path)["scenes"]["scene-a"]
    assert entry["by"] == "me" and [o["points"] for o in entry["objects"]] == [int(m.sum()) for m in first.masks()]
    assert len(entry["steps"]) == 3 and back.log == entry["steps"], "the steps come back with the labels"
    fewer = _set(50, 1, 2)
    save_labels(tmp_path, "scene-a", fewer)
    assert sorted(os.listdir(tmp_path / "pc_mask")) == ["scene-a_0.npy"], "stale masks of the bigger set are gone"
    assert _as_files(load_labels(tmp_path, "scene-a", 50)) == _as_files(fewer)
    assert read_manifest(tmp_path)["scenes"]["scene-a"]["by"] == "me", "an existing entry is kept up to date"
    assert os.listdir(tmp_path / JOURNAL) == ["lock"]
    assert len(load_labels(tmp_path, "nothing-here", 50)) == 0
    with pytest.raises(DatasetError):
        load_labels(tmp_path, "scene-a", 49)
    (tmp_path / "grasp_prompt" / "scene-b.pkl").write_bytes(__import__("pickle").dumps(["only a prompt"]))
    assert load_labels(tmp_path, "scene-b", 50).prompts == ["only a prompt"]


def test_zipped_targets_and_bad_ids_are_refused(tmp_path):
    (tmp_path / "pc_mask.zip").write_bytes(b"PK")
    with pytest.raises(LabelError, match="zip"):
        save_labels(tmp_path, "scene", _set(10, 1, 0))
    with pytest.raises(Exception, match="invalid scene id"):
        save_labels(tmp_path / "other", "frame_001", _set(10, 1, 0))


class _Crash(BaseException):
    """Stands for the process dying: not an Exception, so no clean-up handler runs."""


def test_a_save_stopped_at_any_step_leaves_the_old_or_the_new_set(tmp_path, monkeypatch):
    old, new = _set(40, 3, 3), _set(40, 2, 4)
    step = 0
    while True:
        root = tmp_path / f"run{step}"
        save_labels(root, "scene", old, manifest_entry={"tool": "old"})
        calls = []

        def fault(point, calls=calls, step=step):
            calls.append(point)
            if len(calls) == step + 1:
                raise _Crash(point)

        monkeypatch.setattr(L, "_fault", fault)
        try:
            save_labels(root, "scene", new, manifest_entry={"tool": "new"})
            finished = True
        except _Crash:
            finished = False
        monkeypatch.setattr(L, "_fault", lambda point: None)
        if not list((root / JOURNAL).glob("*.commit")):
            assert _on_disk(root, "scene") in (_as_files(old), _as_files(new)), f"no commit pending, yet a mix at {calls}"
        recover_labels(root)
        after = _as_files(load_labels(root, "scene", 40))
        assert after in (_as_files(old), _as_files(new)), calls
        assert after == _on_disk(root, "scene"), "after recovery a plain reader agrees"
        tool = read_manifest(root)["scenes"]["scene"]["tool"]
        assert tool == ("new" if after == _as_files(new) else "old"), "the manifest moves with its set"
        assert sorted(os.listdir(root / JOURNAL)) == ["lock"]
        if finished:
            break
        step += 1
    assert step > 6, "the save has steps to stop at"


def _kill_sets() -> list:
    rng = np.random.default_rng(0)
    sets = []
    for k in (3, 1):
        s = LabelSet(2000)
        for i in range(k):
            s.add(rng.random(2000) < 0.3, f"object {i} of {k}")
        sets.append(s)
    return sets


KILL_CHILD = f"""
import sys, numpy as np
from annotate.labels.labels import LabelSet
from annotate.labels.label_files import save_labels
{inspect.getsource(_kill_sets)}
sets = _kill_sets()
print("ready", flush=True)
i = 0
while True:
    save_labels(sys.argv[1], "scene", sets[i % 2], manifest_entry={{"tool": "kill test"}})
    i += 1
"""


def test_killing_a_saving_process_at_random_times_leaves_a_complete_set(tmp_path):
    rng = np.random.default_rng(0)
    root = tmp_path / "labels"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    seen, expected = set(), [_as_files(s) for s in _kill_sets()]
    for trial in range(6):
        child = subprocess.Popen([sys.executable, "-c", KILL_CHILD, str(root)], cwd=REPO, env=env, stdout=subprocess.PIPE)
        assert child.stdout.readline().strip() == b"ready"
        time.sleep(float(rng.uniform(0.05, 0.4)))
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
        got = load_labels(root, "scene", 2000)
        assert _as_files(got) in expected, f"trial {trial}: a mix of {len(got)} objects"
        assert sorted(os.listdir(root / "pc_mask")) == [f"scene_{i}.npy" for i in range(len(got))]
        assert _on_disk(root, "scene") == _as_files(got)
        seen.add(len(got))
    assert json.loads((root / "labels.json").read_text())["scenes"]["scene"]["objects"]


def test_a_click_ray_picks_the_first_point_it_passes_near_not_one_behind_or_off_it():
    pts = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.5], [0.004, 0.0, 0.3], [0.0, 0.0, -1.0], [0.05, 0.0, 0.2]])
    assert point_on_ray(pts, [0, 0, 0], [0, 0, 2]) == 2, "the nearest along the ray, within the radius"
    assert point_on_ray(pts, [0, 0, 0], [0, 0, 1], radius=0.001) == 1
    assert point_on_ray(pts, [0, 0, 0], [0, 0, -1]) == 3, "only points in front of the ray's origin"
    assert point_on_ray(pts, [1, 1, 0], [0, 0, 1]) is None
