"""Grounding a prompt in a cloud: the named object's mask, or 'nothing here matches', and what front ends report."""

import sys
from pathlib import Path

import numpy as np

from model.grounding.ground import Grounder, Grounding
from model.training.matcher_train import build_data, train_matcher

sys.path.insert(0, str(Path(__file__).parent))
from test_proposals import tabletop  # noqa: E402

PROMPTS = ["Grasp the red box", "Grasp the blue box", "Grasp the green box"]
ABSENT = ["Grasp the purple kettle", "Grasp the orange teapot", "Grasp the pink wallet", "Grasp the brown ladle"]


class Scenes:
    """Tabletops of a red, a blue and a green box, as a dataset the matcher's training reads."""

    def __init__(self, seeds):
        self.scenes = {str(s): tabletop(np.random.default_rng(s)) for s in seeds}

    def load_points(self, sid):
        return self.scenes[sid][0]

    def load_prompts(self, sid):
        return PROMPTS

    def load_mask(self, sid, i, n):
        return self.scenes[sid][1][i].astype(np.uint8)


def test_the_named_box_is_found_and_an_absent_object_is_not():
    scenes = Scenes(range(12))
    pool = ABSENT * 10 + PROMPTS * 30  # as in a real pool, the absent objects' words are rare and "grasp the" common
    data = build_data(scenes, list(scenes.scenes), np.random.default_rng(0), absent_pool=pool)
    assert sum(t == (len(data.feats[s]),) for s, _, t in data.examples) >= 12, "absent prompts were drawn"
    rng = np.random.default_rng(0)
    text = {p: rng.normal(size=32) for p in {p for _, p, _ in data.examples}}
    grounder = Grounder(train_matcher(data, text, epochs=80, seed=0))
    points, truth, _ = tabletop(np.random.default_rng(99))
    for prompt, mask in zip(PROMPTS, truth):
        g = grounder.ground(points, prompt, text[prompt])
        assert g.found and (g.mask & mask).sum() / (g.mask | mask).sum() > 0.8, prompt
        assert g.object_points == int(g.mask.sum()) and g.readout(prompt).startswith("target:")
    for prompt in ABSENT:
        g = grounder.ground(points, prompt, text[prompt])
        assert not g.found and g.readout(prompt).startswith(f"no object here matches {prompt!r}")


def test_the_report_is_plain_json():
    g = Grounding(False, 0.123456, np.array([True, False, True]), ((0.05, 40), (0.01, 12)))
    assert g.to_json() == {"found": False, "confidence": 0.1235, "object_points": 2,
                           "alternatives": [{"confidence": 0.05, "object_points": 40}, {"confidence": 0.01, "object_points": 12}],
                           "source": "prompt"}
    assert Grounding(False, 0.0, None, ()).to_json()["object_points"] == 0
