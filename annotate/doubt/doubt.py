"""The doubt score of a lifted grasp: P(the label is wrong), from what is known without ground truth.

Its parts are the cloud's margins (:mod:`annotate.doubt.doubt_features`) and the detector's opinion
(:mod:`annotate.doubt.model_opinion`). Each of a few monotone *terms* of those parts becomes a
*surprisal*: -log of the share of good labels at least as extreme (from the good labels' quantiles
in the fitting set), so "never seen on a good label" counts the same whatever its units. A
logistic model over the surprisals turns them into one calibrated probability: one anomaly is
enough, which a linear model over the raw terms cannot say. The quantiles and weights
(``doubt_weights.json``) are fitted by
``benchmarks/bench_review_queue.py --fit`` on a noisy synthetic set whose planted errors are
known (:mod:`annotate.synth.label_noise`), on a seed kept apart from the one the queue is measured on.
Being a probability, the doubts of the grasps not yet reviewed add up to an estimate of the
errors left. A grasp the filters rejected has doubt 1 and its filter's reason.

Each term's contribution (weight x (surprisal - its mean on clean labels)) is what makes a grasp
doubtful; the largest positive ones are the reasons the reviewer reads.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from model.errors import LGrasp6DError


@dataclass(frozen=True)
class Doubt:
    """One grasp's doubt as lifting records it."""

    doubt: float
    parts: dict[str, float]
    reasons: list[str]


WEIGHTS_FILE = Path(__file__).with_name("doubt_weights.json")
FORMAT = "lgrasp6d-doubt/2"
TAIL_PROBS = np.unique(np.concatenate([np.linspace(0.0, 0.99, 100), np.linspace(0.99, 1.0, 51)]))
EXCESS_MAX, EXCESS_MIN, EXCESS_STEP = 0.022, -0.002, 0.003  # m: the opening beyond the object a good label leaves
REASON_MIN = 1.0  # logit units a term must add before it is named as a reason
MAX_REASONS = 3


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0)


def terms(parts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The logistic model's inputs, each growing with doubt, ``(M,)`` each."""
    ratio = np.maximum(parts["width_ratio"], 1e-3)
    p = np.clip(np.nan_to_num(parts["evaluator"], nan=0.5), 1e-4, 1 - 1e-4)
    return {
        "few_held": -np.log1p(parts["held"]),
        "other_object": parts["other_share"],
        "off_object": parts["table_share"],
        "tight": -np.log(parts["clearance"] + 1e-3),
        "too_narrow": _relu(np.log(1.0 / ratio)),
        "too_wide": _relu(np.log(ratio / 1.45)),
        "width_off": np.abs(np.log(ratio / 1.2)),
        # 3 mm steps beyond the margin a good label leaves (up to 2 cm more than the object needs) and below none
        "open_too_far": _relu(parts["excess"] - EXCESS_MAX) / EXCESS_STEP,
        "open_too_little": _relu(EXCESS_MIN - parts["excess"]) / EXCESS_STEP,
        "not_antipodal": 1.0 - parts["antipodal"],
        "duplicate": -np.log(parts["duplicate"] + 0.05),
        "duplicate_2d": -np.log(parts["duplicate_2d"] + 0.05),
        "evaluator_low": np.where(np.isnan(parts["evaluator"]), np.nan, -np.log(p / (1 - p))),
        "model_far": np.log1p(parts["agreement"]),  # NaN without a model: the term then counts as on a clean label
        # terms added for 6-D labels without a 2D source (issue 34); a model fitted before them gives them no weight
        "from_behind": parts.get("facing", np.full(len(ratio), np.nan)),
        "copied": -np.log(parts.get("copy", np.full(len(ratio), np.nan)) + 0.05),
    }


TERMS = tuple(terms({k: np.zeros(1) for k in (
    "held", "other_share", "table_share", "clearance", "width_ratio", "excess", "antipodal", "duplicate", "duplicate_2d",
    "evaluator", "agreement", "facing", "copy")}))


def _describe(term: str, parts: dict[str, float]) -> str:
    """One reason in the reviewer's words, with the number behind it."""
    return {
        "few_held": f"only {parts['held']:.0f} object points between the fingers",
        "other_object": f"{100 * parts['other_share']:.0f}% of the points between the fingers belong to another object",
        "off_object": f"{100 * parts['table_share']:.0f}% of the points between the fingers belong to no object",
        "tight": f"a finger {1000 * parts['clearance']:.1f} mm from the cloud",
        "too_narrow": f"opening {parts['width_ratio']:.2f}x what clears the object",
        "too_wide": f"opening {parts['width_ratio']:.2f}x what clears the object",
        "width_off": f"opening {parts['width_ratio']:.2f}x what clears the object",
        "open_too_far": f"opens {100 * parts['excess']:.1f} cm wider than the object needs",
        "open_too_little": f"opens {100 * -parts['excess']:.1f} cm narrower than the object",
        "not_antipodal": f"contacts square to the closing axis only {parts['antipodal']:.2f}",
        "duplicate": f"near-duplicate of another label (distance {parts['duplicate']:.2f})",
        "duplicate_2d": f"its rectangle nearly repeats another one (distance {parts['duplicate_2d']:.2f})",
        "evaluator_low": f"the evaluator gives it P(success) {parts['evaluator']:.2f}",
        "model_far": f"no model grasp nearby (distance {parts['agreement']:.1f})",
        "from_behind": f"reaches from the side the camera cannot see (facing {parts['facing']:.2f})",
        "copied": f"a copy of another label, width included (distance {parts['copy']:.2f})",
    }[term]


def surprisal(values: np.ndarray, quantiles: np.ndarray, n_clean: int) -> np.ndarray:
    """-log P(a good label's term >= value), from its quantiles at :data:`TAIL_PROBS`; NaN stays NaN."""
    xp = np.asarray(quantiles, float) + np.arange(len(TAIL_PROBS)) * 1e-12  # strictly increasing for interp
    sf = 1.0 - np.interp(values, xp, TAIL_PROBS)
    return -np.log(np.maximum(sf, 0.5 / max(n_clean, 1)))


@dataclass(frozen=True)
class DoubtModel:
    """Good labels' quantiles per term, logistic weights over the surprisals, their clean mean, and provenance."""

    weights: dict[str, float]
    bias: float
    clean_mean: dict[str, float]
    fitted_on: str
    quantiles: dict[str, list[float]]
    n_clean: int

    def surprisals(self, parts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Each term's surprisal ``(M,)``, NaN where the part is missing (no model was asked)."""
        return {k: surprisal(v, self.quantiles[k], self.n_clean) for k, v in terms(parts).items()}

    def _terms(self, parts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The surprisals, a missing one at its clean-label mean, so it adds nothing."""
        return {k: np.where(np.isnan(v), self.clean_mean[k], v) for k, v in self.surprisals(parts).items()}

    def logits(self, parts: dict[str, np.ndarray]) -> np.ndarray:
        t = self._terms(parts)
        return self.bias + sum(self.weights[k] * t[k] for k in TERMS)

    def score(self, parts: dict[str, np.ndarray]) -> np.ndarray:
        """``(M,)`` P(label wrong)."""
        return 1.0 / (1.0 + np.exp(-self.logits(parts)))

    def reasons(self, parts: dict[str, np.ndarray]) -> list[list[str]]:
        """Per grasp, up to three terms that push its doubt up the most, in words."""
        t = self._terms(parts)
        contrib = np.stack([self.weights[k] * (t[k] - self.clean_mean[k]) for k in TERMS], 1)
        out = []
        for g in range(contrib.shape[0]):
            order = np.argsort(-contrib[g], kind="stable")
            named = [TERMS[j] for j in order[:MAX_REASONS] if contrib[g, j] >= REASON_MIN]
            one = {k: float(v[g]) for k, v in parts.items()}
            out.append(list(dict.fromkeys(_describe(k, one) for k in named)))  # width terms can say the same thing
        return out

    def to_json(self) -> dict:
        return {"format": FORMAT, "terms": list(TERMS), "weights": self.weights, "bias": self.bias,
                "clean_mean": self.clean_mean, "fitted_on": self.fitted_on, "n_clean": self.n_clean,
                "quantiles": {k: [float(v) for v in q] for k, q in self.quantiles.items()}}


def fit(parts: dict[str, np.ndarray], wrong: np.ndarray, fitted_on: str, c: float = 1.0) -> DoubtModel:
    """Fit the logistic model to grasps with known truth (``wrong`` (M,) bool), L2-regularised."""
    from sklearn.linear_model import LogisticRegression

    t = terms(parts)
    raw = np.stack([t[k] for k in TERMS], 1)
    wrong = np.asarray(wrong, bool)
    if wrong.all() or not wrong.any():
        raise LGrasp6DError("fitting the doubt model needs both clean and wrong labels")
    known = ~np.isnan(raw).any(0)  # a term no grasp has (no model was asked) gets no weight
    clean = raw[~wrong]
    quantiles = {k: (np.quantile(clean[:, j], TAIL_PROBS) if known[j] else np.zeros(len(TAIL_PROBS))).tolist()
                 for j, k in enumerate(TERMS)}
    x = np.stack([surprisal(raw[:, j], quantiles[k], len(clean)) for j, k in enumerate(TERMS)], 1)
    lr = LogisticRegression(C=c, max_iter=5000).fit(x[:, known], wrong)
    weights, mean = np.zeros(len(TERMS)), np.zeros(len(TERMS))
    weights[known] = lr.coef_[0]
    mean[known] = x[~wrong][:, known].mean(0)
    return DoubtModel({k: float(w) for k, w in zip(TERMS, weights)}, float(lr.intercept_[0]),
                      {k: float(m) for k, m in zip(TERMS, mean)}, fitted_on, quantiles, int(len(clean)))


def save(model: DoubtModel, path: Path = WEIGHTS_FILE) -> Path:
    path.write_text(json.dumps(model.to_json(), indent=1, sort_keys=True) + "\n")
    return path


@lru_cache(maxsize=4)
def load(path: Path = WEIGHTS_FILE) -> DoubtModel:
    """The shipped (or named) doubt model."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise LGrasp6DError(f"cannot read the doubt model {path} ({exc})") from None
    known = list(doc.get("terms", []))
    if doc.get("format") != FORMAT or not known or known != list(TERMS[:len(known)]):
        raise LGrasp6DError(f"{path} is not a {FORMAT} model over the terms {', '.join(TERMS)}")
    # a model fitted before later terms existed gives them no weight (their surprisal sits at its clean mean)
    missing = TERMS[len(known):]
    return DoubtModel({**{k: float(v) for k, v in doc["weights"].items()}, **{k: 0.0 for k in missing}}, float(doc["bias"]),
                      {**{k: float(v) for k, v in doc["clean_mean"].items()}, **{k: 0.0 for k in missing}},
                      str(doc.get("fitted_on", "")),
                      {**{k: [float(x) for x in q] for k, q in doc["quantiles"].items()},
                       **{k: [0.0] * len(TAIL_PROBS) for k in missing}}, int(doc["n_clean"]))
