"""Grasping the object the grounding chose or the user pointed at: sampling restricted to it, passing grasps on it first."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from model.errors import InputError
from model.evaluation.metrics import target_rate
from model.grounding.ground import Grounding
from model.io.ga6d_io import Dataset
from model.sampling.default_checkpoint import DEFAULT_CHECKPOINT
from model.sampling.detector import Detector
from model.sampling.pipeline import Pipeline, deliver_order
from model.sampling.plan import DetectRequest
from model.sampling.target import centroid_target

SCENES = Path(__file__).resolve().parents[2] / "scenes"
SCENE = "synth-0-000000"
FAST = dict(n=16, steps=8, oversample=2)


@pytest.fixture(scope="module")
def shipped() -> Pipeline:
    if not Path(DEFAULT_CHECKPOINT).is_file():
        pytest.skip(f"the shipped checkpoint {DEFAULT_CHECKPOINT} is not here")
    return Pipeline(Detector.from_checkpoint(DEFAULT_CHECKPOINT))


@pytest.fixture(scope="module")
def demo():
    ds = Dataset(SCENES)
    points = ds.load_points(SCENE)
    prompts = ds.load_prompts(SCENE)
    return points, prompts, [ds.load_mask(SCENE, i, len(points)).astype(bool) for i in range(len(prompts))]


def test_a_pointed_object_gets_the_grasps_whatever_the_prompt_names(shipped, demo):
    points, prompts, masks = demo
    # The prompt names the hammer (object 0); the user points at the orange book (object 5) instead.
    own = shipped.run(points, DetectRequest(prompts[0], seed=3, **FAST))
    pointed = shipped.run(points, DetectRequest(prompts[0], seed=3, **FAST), target=Grounding.pointed(masks[5], "clicked object"))
    assert target_rate(points[:, :3], masks[5], pointed.poses, pointed.widths) >= 0.9
    assert target_rate(points[:, :3], masks[5], own.poses, own.widths) <= 0.2, "without the target the prompt's object is grasped"
    g = pointed.grounding
    assert g.found and g.source == "clicked object" and g.object_points == int(masks[5].sum())
    assert g.readout("anything") == f"target: clicked object ({int(masks[5].sum())} points)"
    assert pointed.grasps()[0]["passed"]


def test_when_nothing_matches_the_grasps_land_on_the_best_guess_and_say_so(shipped, demo, monkeypatch):
    """The matcher prefers *none* (confidence 0.2) for a vague prompt, its best proposal the book: the grasps go to the
    book, not to wherever the model's own segmentation points, and the delivery still says nothing was found."""
    from model import defaults

    points, _, masks = demo
    guess = Grounding(False, 0.2, masks[5], ((0.1, 40),))
    monkeypatch.setattr(shipped, "ground", lambda pts, prompt, digest=None: guess)
    request = DetectRequest("grasp the thing", seed=3, **FAST)
    out = shipped.run(points, request)
    assert not out.grounding.found and out.grounding.confidence == 0.2
    on_guess = target_rate(points[:, :3], masks[5], out.poses, out.widths)
    monkeypatch.setattr(defaults, "SAMPLE_ON_BEST_GUESS", False)
    own = shipped.run(points, request)
    on_own = target_rate(points[:, :3], masks[5], own.poses, own.widths)
    assert on_guess >= 0.8 and on_own <= 0.3, (on_guess, on_own)


def test_a_small_object_without_a_centroid_of_its_own_still_gets_one(shipped, demo):
    points, _, masks = demo
    scene = shipped.scenes.get(shipped.detector, points, 0)
    for mask in masks:
        inside = centroid_target(points, mask, scene)
        assert inside.any() and inside.sum() <= max(2, mask.sum() // 4)
    one = np.zeros(len(points), bool)
    one[np.flatnonzero(masks[4])[0]] = True  # one point of the 35-point marker
    assert centroid_target(points, one, scene).sum() >= 1


def test_a_target_of_the_wrong_size_or_empty_is_refused(shipped, demo):
    points, prompts, _ = demo
    with pytest.raises(InputError, match="target mask has 10 entries"):
        shipped.run(points, DetectRequest(prompts[0], **FAST), target=Grounding.pointed(np.ones(10, bool)))
    with pytest.raises(InputError, match="selects no point"):
        Grounding.pointed(np.zeros(len(points), bool))


def test_passing_grasps_on_the_target_come_before_passing_ones_elsewhere():
    passed = np.array([True, True, True, False])
    score = np.array([0.9, 0.5, 0.7, 0.99])
    on = np.array([False, True, True, False])
    assert deliver_order(passed, score, 4, on).tolist() == [2, 1, 0, 3]
    assert deliver_order(passed, score, 4).tolist() == [0, 2, 1, 3]


def _drawn_prompts(pipeline: Pipeline, monkeypatch) -> list:
    """Record each sampling call's prompt and rows."""
    calls = []
    real = pipeline.detector.run

    def recording(plan, scene, **kw):
        calls.append((plan.prompt, kw.get("rows"), kw.get("second")))
        return real(plan, scene, **kw)
    monkeypatch.setattr(pipeline.detector, "run", recording)
    return calls


def test_a_grounded_object_gets_half_its_candidates_from_the_words_and_half_from_the_anchor_alone(shipped, demo,
                                                                                                  monkeypatch):
    """On real clouds the words pull grasps off the object the matcher chose; the anchor alone does not. So half the
    candidates are drawn with the neutral prompt and the delivery chooses among all (the raw rows stay the words')."""
    from model.defaults import TARGET_PROMPT

    points, prompts, masks = demo
    request = DetectRequest(prompts[0], seed=3, **FAST)  # 16 grasps, 32 candidates
    monkeypatch.setattr(shipped, "ground", lambda pts, prompt, digest=None: Grounding(True, 0.9, masks[0], ()))
    calls = _drawn_prompts(shipped, monkeypatch)
    plain = shipped.run(points, request)
    assert calls == [(prompts[0], None, (16, TARGET_PROMPT))], "one draw: rows 16.. guided by the neutral prompt"
    calls.clear()
    early = []
    shown = shipped.run(points, request, on_first=early.append)  # the viewer's rounds: the first is the words'
    assert calls == [(prompts[0], (0, 16), (16, TARGET_PROMPT)), (prompts[0], (16, 32), (16, TARGET_PROMPT))]
    assert len(early) == 1
    np.testing.assert_allclose(shown.poses, plain.poses, rtol=1e-4, atol=1e-5)
    assert target_rate(points[:, :3], masks[0], plain.poses, plain.widths) >= 0.8
    calls.clear()
    shipped.run(points, request, target=Grounding.pointed(masks[0]))  # pointed: the neutral prompt only
    shipped.run(points, replace(request, ground=False))  # nothing grounded: the words only
    assert calls == [(TARGET_PROMPT, None, None), (prompts[0], None, None)]
