"""The doubt model: surprisals against good labels, a calibrated logistic fit, reasons in words, a file round trip."""

import numpy as np
import pytest

from annotate.doubt import doubt
from annotate.doubt.doubt_features import FEATURES, grasp_distance, rect_distance, rect_duplicates
from model.errors import LGrasp6DError


def _parts(rng, n, wrong_share=0.05):
    parts = {k: rng.normal(0.0, 1.0, n) for k in FEATURES}
    parts.update(held=rng.integers(5, 60, n).astype(float), other_share=np.zeros(n), table_share=np.zeros(n),
                 clearance=rng.uniform(0.002, 0.02, n), width_ratio=rng.uniform(1.05, 1.4, n),
                 excess=rng.uniform(0.0, 0.02, n), antipodal=rng.uniform(0, 1, n), duplicate=rng.uniform(0.7, 4, n),
                 duplicate_2d=rng.uniform(2, 10, n), evaluator=rng.uniform(0.9, 1.0, n), agreement=rng.uniform(1, 10, n))
    wrong = rng.random(n) < wrong_share
    k = np.nonzero(wrong)[0]
    half = len(k) // 2
    parts["excess"][k[:half]] = rng.uniform(0.04, 0.08, half)  # opens far too wide
    parts["duplicate_2d"][k[half:]] = rng.uniform(0.0, 0.3, len(k) - half)  # repeats another rectangle
    return parts, wrong


def test_the_fit_ranks_and_calibrates_held_out_labels():
    rng = np.random.default_rng(0)
    model = doubt.fit(*_parts(rng, 6000), fitted_on="test")
    parts, wrong = _parts(rng, 6000)
    p = model.score(parts)
    assert p[wrong].min() > np.quantile(p[~wrong], 0.9), "each kind of anomaly alone makes a label doubtful"
    assert abs(p.sum() - wrong.sum()) < 0.25 * wrong.sum(), "the doubts add up to the errors"
    top = int(np.argmax(p))
    assert model.reasons({k: v[top:top + 1] for k, v in parts.items()})[0], "a doubtful label says why"
    calm = int(np.argmin(p))
    assert model.reasons({k: v[calm:calm + 1] for k, v in parts.items()}) == [[]]


def test_missing_model_parts_count_as_a_clean_label():
    rng = np.random.default_rng(1)
    model = doubt.fit(*_parts(rng, 3000), fitted_on="test")
    parts, _ = _parts(rng, 50)
    blind = dict(parts, evaluator=np.full(50, np.nan), agreement=np.full(50, np.nan))
    p = model.score(blind)
    assert np.isfinite(p).all()
    t = model._terms(blind)
    assert np.allclose(t["evaluator_low"], model.clean_mean["evaluator_low"])


def test_surprisal_grows_with_the_term_and_is_capped():
    q = np.quantile(np.arange(1000.0), doubt.TAIL_PROBS)
    s = doubt.surprisal(np.array([-5.0, 10.0, 500.0, 990.0, 5000.0]), q, 1000)
    assert s[0] == 0.0 and np.all(np.diff(s) >= 0) and s[-1] == pytest.approx(np.log(2000))


def test_save_and_load_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    model = doubt.fit(*_parts(rng, 2000), fitted_on="test")
    path = doubt.save(model, tmp_path / "w.json")
    again = doubt.load(path)
    parts, _ = _parts(rng, 20)
    assert np.allclose(again.score(parts), model.score(parts))
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(LGrasp6DError, match="not a"):
        doubt.load(tmp_path / "bad.json")


def test_fit_needs_both_kinds_of_label():
    rng = np.random.default_rng(3)
    parts, _ = _parts(rng, 100)
    with pytest.raises(LGrasp6DError, match="both"):
        doubt.fit(parts, np.zeros(100, bool), "test")


def test_distances_see_twins_and_repeats():
    pose = np.eye(4)
    twin = pose.copy()
    twin[:3, 0], twin[:3, 1] = -pose[:3, 0], -pose[:3, 1]  # turned 180° about the approach axis
    assert grasp_distance(pose[None], twin[None])[0, 0] == pytest.approx(0.0, abs=1e-6)
    rects = np.array([[1, 100, 100, 30, 10, 89.0], [1, 100.5, 100, 30.3, 10, -89.5], [1, 200, 50, 30, 10, 0.0]])
    assert rect_distance(rects[:1], rects[1:2])[0, 0] < 1.0, "angles wrap at 180°"
    d = rect_duplicates(rects, np.array([0, 2]))
    assert d[0] < 1.0 and d[1] > 10
