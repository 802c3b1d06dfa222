"""Progressive delivery: the first round's checked grasps come early, and the final delivery is the one a single batch gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from model.errors import InputError
from model.io.ga6d_io import Dataset
from model.sampling.detector import Detector
from model.sampling.diffusion import Schedule, sample
from model.sampling.candidates import sample_rounds
from model.sampling.pipeline import Pipeline
from model.sampling.plan import DetectRequest

SCENES = Path(__file__).resolve().parents[2] / "scenes"


@pytest.fixture(scope="module")
def detector(ckpt) -> Detector:
    return Detector.from_checkpoint(ckpt)


@pytest.fixture(scope="module")
def points():
    ds = Dataset(SCENES)
    return ds.load_points(ds.scene_ids()[0])


def test_rows_of_a_ddim_sample_are_those_rows_of_the_whole_batch(detector, points):
    scene = detector.encode_scene(points, 3)
    text = detector.encode_text(["grasp the bowl"])[0]
    whole = sample(detector.net, detector.schedule, scene.context, text, 24,
                   generator=torch.Generator().manual_seed(7), sampler="ddim", steps=5)
    head = sample(detector.net, detector.schedule, scene.context, text, 24, rows=(0, 8),
                  generator=torch.Generator().manual_seed(7), sampler="ddim", steps=5)
    tail = sample(detector.net, detector.schedule, scene.context, text, 24, rows=(8, 24),
                  generator=torch.Generator().manual_seed(7), sampler="ddim", steps=5)
    torch.testing.assert_close(torch.cat([head, tail]), whole, rtol=1e-4, atol=1e-5)
    with pytest.raises(InputError, match="deterministic"):
        sample(detector.net, Schedule.linear(200), scene.context, text, 24, rows=(0, 8), sampler="ddpm")


@pytest.mark.parametrize("form_name", ["cfg", "where"])  # one network pass for both prompts; two for the attention edit
def test_rows_guided_by_a_second_prompt_are_those_rows_of_its_own_draw(detector, points, form_name):
    """One draw whose later rows follow another prompt gives each prompt's rows as its own draw does."""
    from model.sampling.default_checkpoint import DEFAULT_CHECKPOINT
    from model.sampling.guidance import guidance_form

    if form_name == "where":  # the attention edit needs an anchored network: the shipped one
        if not Path(DEFAULT_CHECKPOINT).is_file():
            pytest.skip(f"the shipped checkpoint {DEFAULT_CHECKPOINT} is not here")
        detector = Detector.from_checkpoint(DEFAULT_CHECKPOINT)
    scene = detector.encode_scene(points, 3)
    words, neutral = detector.encode_text(["grasp the bowl", "Grasp the object"])
    kw = dict(sampler="ddim", steps=5, form=guidance_form(form_name))
    split = sample(detector.net, detector.schedule, scene.context, words, 24, second=(8, neutral),
                   generator=torch.Generator().manual_seed(7), **kw)
    head = sample(detector.net, detector.schedule, scene.context, words, 24, rows=(0, 8),
                  generator=torch.Generator().manual_seed(7), **kw)
    tail = sample(detector.net, detector.schedule, scene.context, neutral, 24, rows=(8, 24),
                  generator=torch.Generator().manual_seed(7), **kw)
    torch.testing.assert_close(split, torch.cat([head, tail]), rtol=1e-4, atol=1e-5)
    later = sample(detector.net, detector.schedule, scene.context, words, 24, second=(8, neutral), rows=(4, 24),
                   generator=torch.Generator().manual_seed(7), **kw)
    torch.testing.assert_close(later, split[4:], rtol=1e-4, atol=1e-5), "rows of a split draw: the split stays at row 8"


def test_the_first_round_arrives_checked_and_the_final_delivery_is_unchanged(detector, points):
    request = DetectRequest("grasp the bowl", n=16, oversample=4, steps=6, seed=2)
    plain = Pipeline(detector).run(points, request)
    early = []
    shown = Pipeline(detector).run(points, request, on_first=early.append)
    assert len(early) == 1, "one early delivery: the first round"
    first = early[0]
    assert first.stage == "first 16 of 64 candidates" and shown.stage == "" and plain.stage == ""
    assert len(first.widths) == 16 and len(first.raw.widths) == 16
    assert first.verdicts.passed.sum() <= 16 and "first" not in first.timings
    assert 0 < shown.timings["first"] <= shown.timings["total"]
    np.testing.assert_allclose(shown.raw.vectors, plain.raw.vectors, rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(shown.verdicts.passed, plain.verdicts.passed)
    np.testing.assert_allclose(shown.poses, plain.poses, rtol=1e-4, atol=1e-5)
    # the first round's candidates are the final one's first rows
    np.testing.assert_allclose(first.raw.vectors, shown.raw.vectors[:16], rtol=1e-4, atol=1e-5)


def test_ddpm_and_raw_requests_draw_in_one_round(detector, points):
    plan = Pipeline(detector).plan(DetectRequest("grasp the bowl", n=8, sampler="ddpm"))
    assert sample_rounds(plan) == [(0, plan.samples)]
    raw = Pipeline(detector).plan(DetectRequest("grasp the bowl", n=8, raw=True))
    assert sample_rounds(raw) == [(0, 8)]
    ddim = Pipeline(detector).plan(DetectRequest("grasp the bowl", n=8, oversample=3))
    assert sample_rounds(ddim) == [(0, 8), (8, 24)]
    early = []
    Pipeline(detector).run(points, DetectRequest("grasp the bowl", n=4, oversample=2, raw=True, steps=3), on_first=early.append)
    assert early == [], "a raw request has one round: nothing early"


def test_a_ddpm_detection_shown_progressively_runs_in_one_round(detector, points):
    early = []
    out = Pipeline(detector).run(points, DetectRequest("grasp the bowl", n=4, oversample=2, sampler="ddpm"), on_first=early.append)
    assert early == [] and len(out.widths) == 4 and len(out.raw.widths) == 8
