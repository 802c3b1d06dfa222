"""Fuzzing the file readers: every input loads or fails with the project's own error, one line, naming the file.

Seeds are fixed (``derandomize``) and example counts bounded so CI time is bounded; a longer run:
``LGRASP6D_FUZZ_EXAMPLES=5000 python -m pytest tests/reliability -k fuzz``.
"""

from __future__ import annotations

import io
import os
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from annotate.lift.ga2d_io import GA2DDataset
from app.api.captures import depth_capture, points_capture
from app.clouds.scene_sources import CloudFolderSource, RGBDSource
from model.io.checkpoint import load_checkpoint
from model.errors import LGrasp6DError
from model.io.ga6d_io import Dataset

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "scenes"
EXAMPLES = int(os.environ.get("LGRASP6D_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _seed_bytes() -> dict[str, bytes]:
    sid = "synth-0-000000"
    return {
        "pc": (SCENES / "pc" / f"{sid}.npy").read_bytes(),
        "pc_mask": (SCENES / "pc_mask" / f"{sid}_0.npy").read_bytes(),
        "grasp": (SCENES / "grasp" / f"{sid}_0").read_bytes(),
        "grasp_prompt": (SCENES / "grasp_prompt" / f"{sid}.pkl").read_bytes(),
    }


SEEDS = _seed_bytes()


@st.composite
def mutated(draw, seed: bytes):
    """A real file with a few bytes flipped, a cut, or junk spliced in."""
    data = bytearray(seed)
    how = draw(st.sampled_from(["flip", "truncate", "splice", "header"]))
    if how == "flip":
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, len(data) - 1))
            data[i] = draw(st.integers(0, 255))
    elif how == "truncate":
        data = data[: draw(st.integers(0, len(data) - 1))]
    elif how == "splice":
        i = draw(st.integers(0, len(data)))
        data[i:i] = draw(st.binary(min_size=1, max_size=64))
    else:
        i = draw(st.integers(0, min(len(data) - 1, 160)))
        data[i : i + 8] = draw(st.binary(min_size=8, max_size=8))
    return bytes(data)


def _one_line_error(exc: BaseException, name: str) -> None:
    text = str(exc)
    assert isinstance(exc, LGrasp6DError), f"{type(exc).__name__}: {text}"
    assert "\n" not in text and name in text, text


def _load_kind(root: Path, kind: str) -> None:
    ds = Dataset(root)
    sid = "s"
    {"pc": lambda: ds.load_points(sid), "pc_mask": lambda: ds.load_mask(sid, 0),
     "grasp": lambda: ds.load_grasps(sid, 0), "grasp_prompt": lambda: ds.load_prompts(sid)}[kind]()


NAMES = {"pc": "s.npy", "pc_mask": "s_0.npy", "grasp": "s_0", "grasp_prompt": "s.pkl"}


@pytest.mark.parametrize("kind", sorted(SEEDS))
def test_fuzz_dataset_files_in_folders(kind, tmp_path_factory):
    @FUZZ
    @given(data=mutated(SEEDS[kind]))
    def run(data):
        root = tmp_path_factory.mktemp("fz")
        (root / kind).mkdir()
        (root / kind / NAMES[kind]).write_bytes(data)
        try:
            _load_kind(root, kind)
        except Exception as exc:  # noqa: BLE001 - the property is about which exceptions escape
            _one_line_error(exc, NAMES[kind])

    run()


@pytest.mark.parametrize("kind", ["pc", "grasp"])
def test_fuzz_dataset_files_in_zips(kind, tmp_path_factory):
    @FUZZ
    @given(data=mutated(SEEDS[kind]), member=st.sampled_from(["ok", "traversal", "absolute"]))
    def run(data, member):
        root = tmp_path_factory.mktemp("fzz")
        name = {"ok": f"{kind}/{NAMES[kind]}", "traversal": f"{kind}/../../{NAMES[kind]}", "absolute": f"/{kind}/{NAMES[kind]}"}[member]
        with zipfile.ZipFile(root / f"{kind}.zip", "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(name, data)
        try:
            _load_kind(root, kind)
        except Exception as exc:  # noqa: BLE001
            assert isinstance(exc, LGrasp6DError), f"{type(exc).__name__}: {exc}"
            assert "\n" not in str(exc)

    run()


def test_fuzz_ga2d_reader(tmp_path_factory, synth_root):
    seeds = {
        "image": next((synth_root / "image").iterdir()).read_bytes(),
        "grasp_label_positive": next((synth_root / "grasp_label_positive").iterdir()).read_bytes(),
        "prompt": next((synth_root / "prompt").iterdir()).read_bytes(),
        "depth": next((synth_root / "depth").iterdir()).read_bytes(),
    }
    files = {"image": "a.jpg", "grasp_label_positive": "a_0.pt", "prompt": "a.pkl", "depth": "a.npy"}

    @FUZZ
    @given(folder=st.sampled_from(sorted(seeds)), data=st.data())
    def run(folder, data):
        blob = data.draw(mutated(seeds[folder]))
        root = tmp_path_factory.mktemp("fz2d")
        (root / folder).mkdir()
        (root / folder / files[folder]).write_bytes(blob)
        try:
            GA2DDataset(root).load_scene("a")
        except Exception as exc:  # noqa: BLE001
            _one_line_error(exc, files[folder])

    run()


def test_fuzz_cloud_and_rgbd_importers(tmp_path_factory):
    import open3d as o3d

    rng = np.random.default_rng(0)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(rng.uniform(0, 1, (2000, 3))))
    tmp = tmp_path_factory.mktemp("ply-seed")
    o3d.io.write_point_cloud(str(tmp / "x.ply"), pcd, write_ascii=True)
    ply = (tmp / "x.ply").read_bytes()

    @FUZZ
    @given(data=mutated(ply), suffix=st.sampled_from([".ply", ".npy"]))
    def run(data, suffix):
        root = tmp_path_factory.mktemp("fzc")
        (root / f"c{suffix}").write_bytes(data if suffix == ".ply" else data[:500])
        try:
            CloudFolderSource(root).load("c")
        except Exception as exc:  # noqa: BLE001
            _one_line_error(exc, f"c{suffix}")

    run()

    @FUZZ
    @given(intr=st.dictionaries(st.sampled_from(["fx", "fy", "cx", "cy", "depth_scale"]),
                                st.one_of(st.floats(allow_nan=True), st.text(max_size=3), st.none()), max_size=5),
           junk=st.binary(max_size=64))
    def frames(intr, junk):
        import json

        root = tmp_path_factory.mktemp("fzr")
        from PIL import Image

        Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(root / "color.png")
        (root / "depth.png").write_bytes(junk or b"x")
        (root / "intrinsics.json").write_text(json.dumps(intr))
        try:
            RGBDSource(root).load(root.name)
        except Exception as exc:  # noqa: BLE001
            assert isinstance(exc, LGrasp6DError) and "\n" not in str(exc), f"{type(exc).__name__}: {exc}"

    frames()


def test_fuzz_checkpoint_loading(ckpt, tmp_path_factory):
    seed = ckpt.read_bytes()

    @settings(max_examples=max(10, EXAMPLES // 3), derandomize=True, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(data=mutated(seed))
    def run(data):
        path = tmp_path_factory.mktemp("fzk") / "c.pt"
        path.write_bytes(data)
        try:
            load_checkpoint(path, "minilm")
        except Exception as exc:  # noqa: BLE001
            _one_line_error(exc, "c.pt")

    run()


def test_fuzz_upload_parsers():
    good = io.BytesIO()
    np.save(good, np.random.default_rng(0).uniform(0.1, 0.9, (1000, 3)))

    @FUZZ
    @given(data=mutated(good.getvalue()), intr=st.text(max_size=40))
    def run(data, intr):
        for call in (lambda: points_capture(data), lambda: depth_capture(data, "d.npy", intr), lambda: depth_capture(data, "d.png", intr)):
            try:
                call()
            except Exception as exc:  # noqa: BLE001
                assert isinstance(exc, LGrasp6DError) and "\n" not in str(exc), f"{type(exc).__name__}: {exc}"

    run()


def test_hostile_torch_file_runs_nothing(tmp_path):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    path = tmp_path / "evil.pt"
    torch.save({"format": "lgrasp6d-checkpoint/1", "model": Payload()}, path)
    with pytest.raises(LGrasp6DError):
        load_checkpoint(path, "minilm")
    assert not marker.exists()
    with open(tmp_path / "evil.pkl", "wb") as fh:
        pickle.dump(Payload(), fh)
    (tmp_path / "grasp_prompt").mkdir()
    (tmp_path / "evil.pkl").rename(tmp_path / "grasp_prompt" / "s.pkl")
    with pytest.raises(LGrasp6DError, match="s.pkl"):
        Dataset(tmp_path).load_prompts("s")
    assert not marker.exists()
