"""Shared test fixtures: the real Grasp-Anything-6D samples in ../shared (skipped when absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO.parent / "shared" / "fixtures" / "grasp-anything-6d"


@pytest.fixture(scope="session")
def samples_root() -> Path:
    """The real public samples (190 partial scenes); tests that need them skip without ../shared."""
    if not SAMPLES.is_dir():
        pytest.skip(f"real Grasp-Anything-6D samples not found at {SAMPLES} (they live in ../shared, outside the repo)")
    return SAMPLES


@pytest.fixture(scope="session")
def sample_grasps(samples_root):
    """All real grasp sets as (name, poses, widths), loaded with the project's safe reader."""
    from model.ga6d_io import Dataset

    ds = Dataset(samples_root)
    out = []
    for sid in ds.scene_ids():
        for i in sorted(ds.files(sid).grasps):
            g = ds.load_grasps(sid, i)
            out.append((f"{sid}_{i}", g.poses, g.widths))
    return out


@pytest.fixture(scope="session")
def sample_points(samples_root):
    """All real point clouds as a list of (P, 6) arrays."""
    from model.ga6d_io import Dataset

    ds = Dataset(samples_root)
    return [ds.load_points(s) for s in ds.scene_ids() if ds.files(s).pc]


@pytest.fixture(autouse=True)
def text_cache(tmp_path_factory, monkeypatch):
    """Prompt embeddings go to a per-session temp cache, never to the user's ~/.cache."""
    from model.text_encoder import CACHE_ENV

    monkeypatch.setenv(CACHE_ENV, str(tmp_path_factory.getbasetemp() / "text-cache"))


@pytest.fixture(scope="session")
def ckpt(tmp_path_factory) -> Path:
    """A tiny random-weight MiniLM checkpoint in the current format, for exercising the tools."""
    import torch

    from model.checkpoint import save_checkpoint
    from model.network import LGrasp6DNet

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    config = {"dim": 384, "T": 200, "schedule": "paper", "width": "normalized"}
    return save_checkpoint(path, LGrasp6DNet(384).state_dict(), config, "minilm")


# Shared synthetic output: one small run with the 2D layout, made once per session through the CLI.
N_SCENES = 3
SEED = 7


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory):
    """3 scenes (seed 7) with the 2D layout, written by ``lgrasp6d synth --workers 1``."""
    from app.cli import main as _cli_main

    out = tmp_path_factory.mktemp("synth") / "w1"
    rc = _cli_main(["synth", "--out", str(out), "--scenes", str(N_SCENES), "--seed", str(SEED), "--workers", "1", "--grasp-anything-2d", "--quiet"])
    assert rc == 0
    return out
