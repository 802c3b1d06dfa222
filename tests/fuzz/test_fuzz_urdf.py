"""The atheris harness for the URDF reader: its seeds load, cut seeds fail cleanly, and a bounded coverage-guided run finds no crash."""

import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import fuzz_urdf as harness_module  # noqa: E402
from harness import bounded_run, replay  # noqa: E402


def test_the_seed_corpus_checks_and_cut_seeds_fail_cleanly():
    from app.ik.urdf_check import check_urdf_bytes

    left = lambda: set(Path(tempfile.gettempdir()).glob("fuzz-urdf-*"))  # noqa: E731
    before = left()
    seeds = harness_module.seeds()
    assert len(seeds) == 11
    for name, data in seeds.items():
        assert check_urdf_bytes(data, name).links
        replay(harness_module.one_input, data)  # raises on anything but a sound robot or a one-line InputError
        for cut in (len(data) // 3, len(data) - 12):
            replay(harness_module.one_input, data[:cut])
    assert left() == before, "the harness left temporary folders behind"


def test_a_bounded_atheris_run_finds_no_crash(tmp_path):
    pytest.importorskip("atheris", reason="atheris is not installed (pip install atheris); the coverage-guided run is skipped")
    bounded_run(harness_module, tmp_path)
