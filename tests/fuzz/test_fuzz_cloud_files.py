"""The atheris harness for the cloud reader: its seeds read, and a bounded coverage-guided run finds no crash."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

import fuzz_cloud_files as harness_module  # noqa: E402
from harness import bounded_run, replay  # noqa: E402


def test_the_seed_corpus_reads_and_cut_seeds_fail_cleanly():
    from app.clouds.cloud_files import read_cloud_bytes

    seeds = harness_module.seeds()
    assert len(seeds) == 18
    for name, data in seeds.items():
        cloud = read_cloud_bytes(data, name)
        assert cloud.shape[1] == (6 if "rgb" in name or "faces" in name or "organised" in name else 3)
        assert np.isfinite(cloud).all() or "organised" in name
        for cut in (len(data) // 3, len(data) - 5):
            replay(harness_module.one_input, data[:cut])  # raises on anything but a one-line DatasetError or a sound array


def test_a_bounded_atheris_run_finds_no_crash(tmp_path):
    pytest.importorskip("atheris", reason="atheris is not installed (pip install atheris); the coverage-guided run is skipped")
    bounded_run(harness_module, tmp_path)
