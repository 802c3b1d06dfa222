"""Guidance forms: how the prompt-free, prompted and negative branches' noise become one step's noise.

Each form is a pure function of the branch outputs for one batch of grasps, ``e0`` (prompt
dropped), ``et`` (the prompt) and ``en`` ``(k, n, 7)`` (one row per negative: the learned t~ and/or
each user-named negative, each its own branch — never an average of embeddings the model never
saw). ``w`` is each form's main scale, ``w_neg`` the separate negative strength where a form has one:

* ``paper``: ``e0 + w (et - mean_j en_j)``, the paper's equation (at w = 0.2 it is 80 % prompt-free);
* ``cfg``: negative-prompt classifier-free guidance as text-to-image models use it,
  ``en + w (et - en)`` (``w = 1`` is the conditional model);
* ``composable``: composable negation (Liu et al. 2022), ``e0 + w (et - e0) - w_neg mean_j (en_j - e0)``;
* ``perp``: Perp-Neg (Armandpour et al. 2023): like ``composable`` but only the part of each
  negative direction orthogonal to the positive one is removed, so a negative that shares the
  prompt's meaning ("green bowl" against "red bowl") does not cancel it;
* ``where``: negation on *where to grasp*: the prompted branch, with its anchor fed attention
  ``log pi ∝ log a_t - w mean_j (log a_nj - log a_0)`` (tokens the negatives look at more than the
  prompt-free model does are avoided); needs an anchored network.

:data:`NEUTRAL` holds each form's setting that is exactly the plain conditional model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from model.defaults import DEFAULT_GUIDANCE, GUIDANCE_SCALES
from model.errors import InputError

FORMS = tuple(GUIDANCE_SCALES)
NEUTRAL = {"cfg": (1.0, None), "composable": (1.0, 0.0), "perp": (1.0, 0.0), "where": (0.0, None)}  # paper has none


@dataclass(frozen=True)
class GuidanceForm:
    """A guidance form and its scales; build with :func:`guidance_form` (which fills the defaults)."""

    name: str = DEFAULT_GUIDANCE
    w: float = GUIDANCE_SCALES[DEFAULT_GUIDANCE][0]
    w_neg: float | None = GUIDANCE_SCALES[DEFAULT_GUIDANCE][1]

    @property
    def needs_null(self) -> bool:
        """Whether the prompt-free branch is computed (``cfg`` does without it)."""
        return self.name != "cfg"

    @property
    def edits_attention(self) -> bool:
        """Whether the form acts on the anchor's attention rather than on the noise."""
        return self.name == "where"

    def describe(self) -> str:
        """Short text for readouts and tables, e.g. ``composable w=1 w_neg=0.5``."""
        return f"{self.name} w={self.w:g}" + ("" if self.w_neg is None else f" w_neg={self.w_neg:g}")


def guidance_form(name: str | None = None, w: float | None = None, w_neg: float | None = None) -> GuidanceForm:
    """The form ``name`` (default :data:`~model.defaults.DEFAULT_GUIDANCE`) with its default scales where not given."""
    name = DEFAULT_GUIDANCE if name is None else name
    if name not in GUIDANCE_SCALES:
        raise InputError(f"unknown guidance form {name!r} ({', '.join(FORMS)})")
    default_w, default_neg = GUIDANCE_SCALES[name]
    w = default_w if w is None else _scale("guidance scale w", w)
    if default_neg is None:
        if w_neg is not None:
            raise InputError(f"guidance form {name!r} has no separate negative strength (w_neg)")
    else:
        w_neg = default_neg if w_neg is None else _scale("negative strength w_neg", w_neg)
    return GuidanceForm(name, w, w_neg)


def _scale(what: str, value: object) -> float:
    """``value`` as a finite float; a bool, a string or a non-finite number is an :class:`InputError`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(value):
        raise InputError(f"{what} must be a finite number, got {value!r}")
    return float(value)


def combine(form: GuidanceForm, e0: torch.Tensor | None, et: torch.Tensor, en: torch.Tensor) -> torch.Tensor:
    """One step's noise ``(n, 7)`` from the branch outputs (``en`` ``(k, n, 7)``, ``k >= 1``)."""
    if form.name == "paper":
        return e0 + form.w * (et - en.mean(0))
    if form.name == "cfg":
        neg = en.mean(0)
        return neg + form.w * (et - neg)
    if form.name == "composable":
        return e0 + form.w * (et - e0) - form.w_neg * (en - e0).mean(0)
    if form.name == "perp":
        pos = et - e0
        neg = en - e0  # (k, n, 7)
        along = (neg * pos).sum(-1, keepdim=True) / pos.pow(2).sum(-1, keepdim=True).clamp_min(1e-12)
        return e0 + form.w * pos - form.w_neg * (neg - along * pos).mean(0)
    if form.name == "where":
        return et  # the prompted branch, already anchored on the negated attention (negated_attention)
    raise InputError(f"unknown guidance form {form.name!r} ({', '.join(FORMS)})")


def negated_attention(form: GuidanceForm, a0: torch.Tensor, at: torch.Tensor, an: torch.Tensor) -> torch.Tensor:
    """``pi ∝ exp(log a_t - w mean_j (log a_nj - log a_0))`` over the tokens (last axis); ``an`` ``(k, ..., n)``."""
    log = lambda a: torch.log(a.clamp_min(1e-12))  # noqa: E731
    logits = log(at) - form.w * (log(an) - log(a0)).mean(0)
    return torch.softmax(logits, -1)
