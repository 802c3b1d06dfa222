"""Shared synthetic output for the annotate tests: one small run, made once per session through the CLI."""

from __future__ import annotations

import pytest

from app.cli import main

N_SCENES = 3
SEED = 7


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory):
    """3 scenes (seed 7) with the 2D layout, written by ``lgrasp6d synth --workers 1``."""
    out = tmp_path_factory.mktemp("synth") / "w1"
    rc = main(["synth", "--out", str(out), "--scenes", str(N_SCENES), "--seed", str(SEED), "--workers", "1", "--grasp-anything-2d", "--quiet"])
    assert rc == 0
    return out
