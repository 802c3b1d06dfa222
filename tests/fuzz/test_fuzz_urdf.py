"""The atheris harness for the URDF reader: its seeds load, cut seeds fail cleanly, and a bounded coverage-guided run finds no crash."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

HARNESS = Path(__file__).with_name("fuzz_urdf.py")
RUNS = 2000


def _harness():
    spec = importlib.util.spec_from_file_location("fuzz_urdf", HARNESS)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_seed_corpus_checks_and_cut_seeds_fail_cleanly():
    harness = _harness()
    from app.ik.urdf_check import check_urdf_bytes

    seeds = harness.seeds()
    assert len(seeds) == 11
    for name, data in seeds.items():
        assert check_urdf_bytes(data, name).links
        harness.one_input(data)  # raises on anything but a sound robot or a one-line InputError
        for cut in (len(data) // 3, len(data) - 12):
            harness.one_input(data[:cut])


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
