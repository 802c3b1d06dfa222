"""The atheris harness for the cloud reader: its seeds read, and a bounded coverage-guided run finds no crash."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HARNESS = Path(__file__).with_name("fuzz_cloud_files.py")
RUNS = 2000


def _harness():
    spec = importlib.util.spec_from_file_location("fuzz_cloud_files", HARNESS)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_seed_corpus_reads_and_cut_seeds_fail_cleanly():
    harness = _harness()
    from app.cloud_files import read_cloud_bytes

    seeds = harness.seeds()
    assert len(seeds) == 18
    for name, data in seeds.items():
        cloud = read_cloud_bytes(data, name)
        assert cloud.shape[1] == (6 if "rgb" in name or "faces" in name or "organised" in name else 3)
        assert np.isfinite(cloud).all() or "organised" in name
        for cut in (len(data) // 3, len(data) - 5):
            harness.one_input(data[:cut])  # raises on anything but a one-line DatasetError or a sound array


def test_a_bounded_atheris_run_finds_no_crash(tmp_path):
    pytest.importorskip("atheris", reason="atheris is not installed (pip install atheris); the coverage-guided run is skipped")
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for name, data in _harness().seeds().items():
        (corpus / name).write_bytes(data)
    run = subprocess.run([sys.executable, str(HARNESS), f"-runs={RUNS}", "-seed=1", "-max_total_time=120", str(corpus)],
                         check=False, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert f"Done {RUNS} runs" in run.stderr, run.stderr[-3000:]
    assert not list(tmp_path.glob("crash-*"))
