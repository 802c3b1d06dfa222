"""A detection resolved once: a request checked and its settings filled in for the loaded checkpoint.

:class:`DetectRequest` is what a front end asks, any field left to its default. :meth:`DetectRequest.plan`
(the pipeline's path) or :func:`plan_detection` (the bare detector's) turn it, with the checkpoint's
:class:`ModelTraits`, into a :class:`DetectionPlan`: NPG on or off, the guidance form with its scales,
the negative mode and prompts, the sampler's diffusion steps and the number of samples. Every rule a
request must satisfy is checked here, once; the detector and the sampler take the plan as it is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from model.defaults import (DEFAULT_N, DEFAULT_OVERSAMPLE, DEFAULT_SAMPLER, MAX_GRASPS, MAX_GRASPS_LARGE,
                            MAX_NEGATIVES, MAX_OVERSAMPLE, MAX_PROMPT, MAX_SEED, MAX_STEPS, MAX_W)
from model.errors import InputError
from model.sampling.diffusion import NEGATIVE_MODES, NegativeMode, sampler_times
from model.sampling.guidance import GuidanceForm, guidance_form

MAX_CANDIDATES = 2048  # K * n never exceeds this (unless n alone does)

Sampler = Literal["ddim", "ddpm"]


@dataclass(frozen=True)
class ModelTraits:
    """What a loaded checkpoint fixes about every detection: its T, and what "NPG" means for it."""

    T: int
    default_npg: bool  # whether a request that does not say guides
    default_form: GuidanceForm  # the form and scales "NPG on" means
    anchor: bool  # whether the network has an anchor (the ``where`` form acts on it)


@dataclass(frozen=True)
class DetectionPlan:
    """One detection, resolved: what the detector and the sampler run, unchecked from here on."""

    prompt: str  # stripped
    samples: int  # grasps to draw
    sampler: Sampler
    times: tuple[int, ...]  # the diffusion steps visited, T down to 1
    npg: bool
    form: GuidanceForm  # combines the branches when ``npg``
    negative_mode: NegativeMode  # "learned" without NPG
    negatives: tuple[str, ...] = ()  # the user's named negatives, stripped (only with "user" / "both")
    seed: int = 0
    request: DetectRequest | None = None  # the pipeline request this plan resolves (None: a bare detector call)

    @property
    def steps(self) -> int:
        """Denoising steps the sampler runs (what a progress bar counts)."""
        return len(self.times)

    @property
    def guided_form(self) -> GuidanceForm | None:
        """The form that shapes these grasps: ``form`` with NPG, None without."""
        return self.form if self.npg else None


def prompt_text(prompt: Any) -> str:
    """``prompt`` stripped; an empty or missing prompt is the one-line error every front end shows."""
    if not isinstance(prompt, str) or not prompt.strip():
        raise InputError("the prompt is empty: name the object to grasp, e.g. 'grasp the blue mug'")
    return prompt.strip()


def progress_interval(every: Any) -> int:
    """A progress callback's interval in steps, checked (an integer >= 1)."""
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise InputError(f"callback interval must be an integer >= 1, got {every!r}")
    return int(every)


def resolve_form(traits: ModelTraits, name: str | None = None, w: float | None = None, w_neg: float | None = None,
                 *, npg: bool = False) -> GuidanceForm:
    """The guidance form a request means: the checkpoint's form and scales for what it leaves out.

    A request naming another form gets that form's own default scales (a ``w`` for ``paper`` means
    nothing for ``cfg``). With ``npg`` the form is about to guide: one that acts on the anchor is
    refused for a network without one.
    """
    d = traits.default_form
    if name is None or name == d.name:
        form = guidance_form(d.name, d.w if w is None else w, d.w_neg if w_neg is None else w_neg)
    else:
        form = guidance_form(name, w, w_neg)
    if npg and form.edits_attention and not traits.anchor:
        raise InputError(f"guidance form {form.name!r} acts on the anchor; this checkpoint has none")
    return form


def resolve_negatives(npg: bool, negatives: tuple[str, ...], mode: str | None) -> tuple[NegativeMode, tuple[str, ...]]:
    """The negative mode and named negatives a request uses: the one rule for every front end.

    Without NPG nothing is negated (mode "learned", no named negatives; naming some is an error). With
    it, ``mode=None`` means ``"both"`` when negatives are named, else ``"learned"``; named negatives
    with mode ``"learned"`` would go unused and are refused, as is ``"user"`` / ``"both"`` with none.
    """
    if mode is not None and mode not in NEGATIVE_MODES:
        raise InputError(f"unknown negative mode {mode!r} ({'|'.join(NEGATIVE_MODES)})")
    texts = []
    for text in negatives:
        if not isinstance(text, str) or not text.strip():
            raise InputError("a negative prompt is empty")
        texts.append(text.strip())
    if not npg:
        if texts:
            raise InputError("negative prompts need negative guidance; turn negative guidance (NPG) on")
        return "learned", ()
    if mode is None:
        mode = "both" if texts else "learned"
    if texts and mode == "learned":
        raise InputError("negative prompts are unused with negative mode 'learned'; use 'user' or 'both'")
    if not texts and mode in ("user", "both"):
        raise InputError(f"negative mode {mode!r} needs at least one negative prompt")
    return mode, tuple(texts)


def plan_detection(
    traits: ModelTraits,
    prompt: Any,
    *,
    samples: int = DEFAULT_N,
    sampler: str = DEFAULT_SAMPLER,
    steps: int | None = None,
    npg: bool | None = None,
    form_name: str | None = None,
    w: float | None = None,
    w_neg: float | None = None,
    negatives: tuple[str, ...] = (),
    negative_mode: str | None = None,
    seed: int = 0,
    request: DetectRequest | None = None,
) -> DetectionPlan:
    """Check a detection's settings against the checkpoint and fill in its defaults (one-line InputError)."""
    text = prompt_text(prompt)
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise InputError(f"number of grasps must be an integer >= 1, got {samples!r}")
    times = sampler_times(traits.T, sampler, steps)
    guide = traits.default_npg if npg is None else bool(npg)
    form = resolve_form(traits, form_name, w, w_neg, npg=guide)
    mode, named = resolve_negatives(guide, tuple(negatives), negative_mode)
    return DetectionPlan(text, int(samples), sampler, times, guide, form, mode, named, int(seed), request)  # type: ignore[arg-type]


@dataclass(frozen=True)
class DetectRequest:
    """Everything a detection depends on; the same request on the same points gives the same grasps.

    ``npg=None`` follows the checkpoint; ``form_name`` names the guidance form and ``w`` / ``w_neg`` its
    scales (None: the checkpoint's, :func:`resolve_form`); ``negative_mode=None`` is ``"both"`` when
    ``negatives`` are named, else ``"learned"`` (:func:`resolve_negatives`). ``steps``: DDIM step count
    (None: ``DEFAULT_STEPS``); DDPM always runs all T (None or T). ``raw`` returns the ``n`` samples as
    drawn, unchecked and unranked; otherwise ``oversample * n`` candidates are drawn.
    """

    prompt: str
    n: int = DEFAULT_N
    sampler: Sampler = DEFAULT_SAMPLER
    steps: int | None = None  # None: DDIM-DEFAULT_STEPS, or all T for DDPM
    w: float | None = None
    npg: bool | None = None
    form_name: str | None = None
    w_neg: float | None = None
    negatives: tuple[str, ...] = ()
    negative_mode: NegativeMode | None = None
    seed: int = 0
    raw: bool = False
    oversample: int = DEFAULT_OVERSAMPLE
    repair: bool = True
    large_n: bool = False  # n up to MAX_GRASPS_LARGE: the commands' --allow-large-n, never the API's
    ground: bool = True  # ground the prompt with the checkpoint's matcher (when it carries one) and grasp that object

    def check_bounds(self) -> None:
        """Refuse a request outside the limits every front end shares (one-line InputError), before any model is loaded."""
        prompt_text(self.prompt)
        if len(self.prompt) > MAX_PROMPT:
            raise InputError(f"the prompt has {len(self.prompt)} characters; at most {MAX_PROMPT} are allowed")
        cap = MAX_GRASPS_LARGE if self.large_n else MAX_GRASPS
        _integer_in("n (grasps returned)", self.n, 1, cap,
                    "" if self.large_n else f"; up to {MAX_GRASPS_LARGE} with --allow-large-n")
        if self.steps is not None:
            _integer_in("steps", self.steps, 1, MAX_STEPS)
        _integer_in("oversample", self.oversample, 1, MAX_OVERSAMPLE)
        _integer_in("seed", self.seed, 0, MAX_SEED)
        for name, value in (("w", self.w), ("w_neg", self.w_neg)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float, np.floating))
                                      or not 0.0 <= float(value) <= MAX_W):
                raise InputError(f"{name} must be a number in 0..{MAX_W:g}, got {value!r}")
        if len(self.negatives) > MAX_NEGATIVES:
            raise InputError(f"{len(self.negatives)} negative prompts; at most {MAX_NEGATIVES} are allowed")
        for text in self.negatives:
            if not isinstance(text, str) or not text.strip() or len(text) > MAX_PROMPT:
                raise InputError(f"negative prompts must be 1..{MAX_PROMPT} characters, got {str(text)[:40]!r}")

    def candidates(self) -> int:
        """How many raw grasps are drawn."""
        return self.n if self.raw else min(self.n * self.oversample, max(MAX_CANDIDATES, self.n))

    def plan(self, traits: ModelTraits) -> DetectionPlan:
        """This request within the shared bounds and resolved for a checkpoint with ``traits``."""
        self.check_bounds()
        return plan_detection(traits, self.prompt, samples=self.candidates(), sampler=self.sampler, steps=self.steps,
                              npg=self.npg, form_name=self.form_name, w=self.w, w_neg=self.w_neg,
                              negatives=self.negatives, negative_mode=self.negative_mode, seed=self.seed, request=self)


def _integer_in(name: str, value: Any, low: int, high: int, hint: str = "") -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise InputError(f"{name} must be an integer in {low}..{high}, got {value!r}{hint}")
