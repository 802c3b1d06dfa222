"""The atheris harnesses of the depth-frame and dataset readers: their seeds read, and bounded runs find no crash."""

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

import fuzz_dataset_files  # noqa: E402
import fuzz_depth_capture  # noqa: E402
from harness import bounded_run, replay  # noqa: E402



def test_the_depth_seeds_make_clouds_and_cut_seeds_fail_cleanly():
    from app.api.captures import depth_capture

    for name, data in fuzz_depth_capture.seeds().items():
        depth, intrinsics, rgb, mask, is_npy = fuzz_depth_capture.unframe(data)
        points, target = depth_capture(depth, "d.npy" if is_npy else "d.png", intrinsics, rgb or None, mask or None)
        assert points.shape == (8192, 6), name
        assert (target is not None) == bool(mask), name
        for cut in (len(data) // 2, len(data) - 3):
            replay(fuzz_depth_capture.one_input, data[:cut])


def test_the_dataset_seeds_validate_and_cut_seeds_fail_cleanly():
    for name, data in fuzz_dataset_files.seeds().items():
        fuzz_dataset_files.read(data[0], data[1:])  # valid: no error
        for cut in (len(data) // 2, len(data) - 2):
            replay(fuzz_dataset_files.one_input, data[:cut])


@pytest.mark.parametrize("harness", [fuzz_depth_capture, fuzz_dataset_files], ids=lambda m: m.__name__)
def test_a_bounded_atheris_run_finds_no_crash(harness, tmp_path):
    pytest.importorskip("atheris", reason="atheris is not installed (pip install atheris); the coverage-guided run is skipped")
    bounded_run(harness, tmp_path)


def test_a_signalling_nan_depth_pixel_is_dropped_without_a_warning():
    """The crash the depth harness found: float32 sNaN pixels warned on the cast to float64."""
    import json
    import warnings

    import numpy as np

    from app.api.captures import depth_capture
    from model.io.npy import dumps_npy

    depth = np.full((48, 64), 0.8, np.float32)
    depth.view(np.uint32)[5, 7] = 0x7F800001  # a signalling NaN
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        points, _ = depth_capture(dumps_npy(depth), "d.npy", json.dumps(fuzz_depth_capture.INTRINSICS))
    assert np.isfinite(points).all()


def test_overflowing_depths_focal_lengths_and_rotations_are_refused_without_a_warning():
    """What the longer runs found: a 1e300 m depth or a 1e-300 px focal length overflowed the
    back-projection, and a grasp 'rotation' with 1e200 entries overflowed the rigidity check."""
    import json
    import warnings

    import numpy as np

    from app.api.captures import depth_capture
    from model.errors import DatasetError, InputError
    from model.io.ga6d_io import validate_grasps
    from model.io.npy import dumps_npy

    depth = np.full((48, 64), 0.8)
    depth[:4] = 1e300  # far beyond any sensor: dropped like a zero pixel
    k = dict(fuzz_depth_capture.INTRINSICS)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        points, _ = depth_capture(dumps_npy(depth), "d.npy", json.dumps(k))
        assert np.isfinite(points).all() and points[:, 2].max() < 1.0
        with pytest.raises(InputError, match="fx and fy must be 1..1e"):
            depth_capture(dumps_npy(depth), "d.npy", json.dumps({**k, "fx": 1e-300}))
        poses = np.repeat(np.eye(4)[None], 2, 0)
        poses[1, 0, 0] = 1e200
        with pytest.raises(DatasetError, match="grasp 1: rotation is not rigid"):
            validate_grasps((poses, np.full(2, 0.05)), "g")


def test_the_fuzzers_earlier_crashes_now_fail_cleanly():
    """Inputs a long run found (kept in tests/fuzz/regressions/, named HARNESS-what.bin), replayed: each must now be a clean error."""
    harnesses = {"dataset-files": fuzz_dataset_files, "depth-capture": fuzz_depth_capture}
    found = sorted((HERE / "regressions").glob("*.bin"))
    assert found
    for path in found:
        harness = next(h for prefix, h in harnesses.items() if path.name.startswith(prefix))
        replay(harness.one_input, path.read_bytes())  # warnings as errors, as in the fuzzer: a warning was a finding
