"""The grounding matcher: trained on a few scenes it picks the named object, and abstains on a prompt naming nothing there."""

import numpy as np
import pytest
import torch

from model.grounding.absent import AbsentPrompts
from model.grounding.features import N_FEATURES, proposal_features, srgb_to_lab
from model.grounding.matcher import N_PAIR, GroundingModel, Matcher
from model.io.checkpoint import CheckpointError
from model.training.matcher_train import MatcherData, train_matcher


def test_absent_prompts_share_no_object_word_with_the_scene():
    """A pool as wide as the robot style's (nouns rare, template and colour words common)."""
    rng = np.random.default_rng(0)
    nouns = ["mug", "banana"] + [f"thing{chr(97 + i)}{chr(97 + j)}" for i in range(8) for j in range(8)]
    pool = [f"{rng.choice(['Grasp', 'Pass me', 'Pick up'])} the {rng.choice(['red', 'blue', 'green'])} {n}" for n in nouns for _ in range(2)]
    absent = AbsentPrompts(pool)
    scene = ["Grasp the red mug", "Pass me the banana"]
    drawn = absent.draw(scene, 10, np.random.default_rng(0))
    assert drawn and all("mug" not in p and "banana" not in p for p in drawn)
    assert "grasp" not in absent.object_words("Grasp the red stapler"), "template words are not object words"


def test_lab_is_the_standard_one():
    lab = srgb_to_lab(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    np.testing.assert_allclose(lab[0], [100, 0, 0], atol=0.1)
    np.testing.assert_allclose(lab[1], [0, 0, 0], atol=0.1)
    np.testing.assert_allclose(lab[2], [53.2, 80.1, 67.2], atol=0.3)


def _toy(rng, n_scenes=60):
    """Scenes of a red, a blue and a green blob; prompts name one colour, or 'purple' (absent)."""
    colours = {"red": (0.85, 0.1, 0.1), "blue": (0.1, 0.2, 0.85), "green": (0.1, 0.7, 0.2)}
    words = {w: rng.normal(size=16) for w in (*colours, "purple")}
    data = MatcherData()
    for s in range(n_scenes):
        order = rng.permutation(3)
        pts, masks = [], []
        for slot, k in enumerate(order):
            xyz = rng.normal((0.1 * slot - 0.1, 0.0, 0.6), 0.01, (200, 3))
            pts.append(np.concatenate([xyz, np.tile(list(colours.values())[k], (200, 1))], 1))
        pts = np.concatenate(pts)
        masks = np.stack([np.arange(600) // 200 == slot for slot in range(3)])
        data.feats.append(proposal_features(pts, masks, None))
        data.masks.append(masks)
        data.scene_ids.append(str(s))
        for slot, k in enumerate(order):
            data.examples.append((s, list(colours)[k], (slot,)))
        data.examples.append((s, "purple", (3,)))
        data.pairs += [np.zeros((3, N_PAIR))] * 4  # no colour word the survey table would read: the text must do
    return data, words


def test_a_trained_matcher_names_colours_and_abstains(tmp_path):
    data, text = _toy(np.random.default_rng(0))
    model = train_matcher(data, text, epochs=60, seed=0)
    test, _ = _toy(np.random.default_rng(1), 20)
    right = [model.match(text[p], test.feats[s], q).choice == t[0] for (s, p, t), q in zip(test.examples, test.pairs) if p != "purple"]
    none = [model.match(text[p], test.feats[s], q).choice is None for (s, p, t), q in zip(test.examples, test.pairs) if p == "purple"]
    assert np.mean(right) > 0.95 and np.mean(none) > 0.9
    loaded = GroundingModel.load(model.save(tmp_path / "m.pt"))
    a, b = model.match(text["red"], test.feats[0], test.pairs[0]), loaded.match(text["red"], test.feats[0], test.pairs[0])
    assert a.choice == b.choice and a.confidence == pytest.approx(b.confidence)


def test_an_untrained_matcher_file_or_a_foreign_one_is_refused(tmp_path):
    torch.save({"format": "something else"}, tmp_path / "x.pt")
    with pytest.raises(CheckpointError, match="not a matcher file"):
        GroundingModel.load(tmp_path / "x.pt")
    (tmp_path / "y.pt").write_bytes(b"not torch")
    with pytest.raises(CheckpointError, match="not a readable"):
        GroundingModel.load(tmp_path / "y.pt")


def test_padding_never_wins():
    net = Matcher(8, N_FEATURES)
    logits = net(torch.zeros(2, 8), torch.zeros(2, 5, N_FEATURES), torch.tensor([[True, True, False, False, False]] * 2),
                 torch.zeros(2, 5, N_PAIR))
    assert logits.shape == (2, 6) and (logits[:, 2:5] < -1e3).all()


def test_an_ensemble_averages_its_members_and_keeps_them_through_a_file(tmp_path):
    data, text = _toy(np.random.default_rng(0), 20)
    ensemble = train_matcher(data, text, epochs=5, seed=3, members=2)
    assert len(ensemble.nets) == 2 and ensemble.info["members"] == 2
    singles = [train_matcher(data, text, epochs=5, seed=s) for s in (3, 4)]  # member k is the single run of seed 3 + k
    s, prompt, _ = data.examples[0]
    feats, pair = data.feats[s], data.pairs[0]
    expect = np.mean([m.match(text[prompt], feats, pair).probs for m in singles], 0)
    np.testing.assert_allclose(ensemble.match(text[prompt], feats, pair).probs, expect, atol=1e-6)
    back = GroundingModel.load(ensemble.save(tmp_path / "e.pt"))
    np.testing.assert_allclose(back.match(text[prompt], feats, pair).probs, expect, atol=1e-6)


def test_a_single_matcher_file_of_the_first_format_still_loads():
    data, text = _toy(np.random.default_rng(0), 10)
    model = train_matcher(data, text, epochs=2, seed=0)
    old = {k: v for k, v in model.to_payload().items() if k != "states"}
    old.update(format="lgrasp6d-matcher/1", state=model.to_payload()["states"][0])
    back = GroundingModel.from_payload(old)
    s, prompt, _ = data.examples[0]
    np.testing.assert_allclose(back.match(text[prompt], data.feats[s], data.pairs[0]).probs,
                               model.match(text[prompt], data.feats[s], data.pairs[0]).probs)
