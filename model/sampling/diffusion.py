"""Diffusion around the denoiser: the schedule and DDPM/DDIM sampling with negative prompt guidance
(the training objective is :mod:`model.training.losses`).

Schedule (beta linear 1e-4 -> 0.02 over T steps; T = 200 in the paper and every shipped checkpoint), two
conventions, both indexed by t = 0..T:

* ``"paper"``: beta_1..beta_T = linspace(1e-4, 0.02, T), alpha_bar_t = prod_{i=1..t} alpha_i,
  alpha_bar_0 = 1 (Ho et al.; the paper's equations).
* ``"reference"``: what the reference code computes and its checkpoints were trained with:
  beta_t = 1e-4 + (0.02 - 1e-4) t / T for t = 0..T and alpha_bar_t = prod_{i=0..t} alpha_i, so
  alpha_bar includes alpha_0 (one step off the textbook). Its seven buffers are :meth:`Schedule.buffers`.

Training draws t uniformly in 1..T. Sampling runs from t = T down to 1 (DDPM: all T steps with
sigma_t = sqrt(beta_t) and no noise at t = 1, as the reference; DDIM: any subset of 1..T ending
at 1, eta = 0 by default, whose last step lands on alpha_bar = 1, the clean grasp).

Guidance: the branches as one batch — the prompt dropped (the prompt times a zero mask, as the
reference trains it), the prompt, and one branch per negative — combined by a guidance form
(:mod:`model.sampling.guidance`; ``paper`` is the paper's ``eps(0) + w (eps(t) - eps(t~))``). The negatives,
chosen by ``negative_mode``:

* ``"learned"``: t~ = negative_net(mean(tokens) - t), the paper's learned negative prompt;
* ``"user"``: the user-named negatives' embeddings u_1..u_k, one branch each;
* ``"both"``: t~ and u_1..u_k.

Each named negative costs one more branch of n grasps per step; combining branch *outputs*
keeps every branch an input the model was trained on (an average of embeddings is not).
``npg=False`` is the plain conditional model eps(g, S, t). ``eps_clip`` clamps the guided noise
to [-eps_clip, eps_clip] (the reference sampler's 1.0; ``None``, the default, turns it off, as
our checkpoints are trained and measured); the grasp itself is never clipped.
"""

from __future__ import annotations

import numbers
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import torch

from model.defaults import DEFAULT_SAMPLER, DEFAULT_STEPS
from model.errors import InputError, LGrasp6DError
from model.sampling.guidance import GuidanceForm, combine, negated_attention
from model.network.network import GRASP_DIM, LGrasp6DNet, SceneContext

Convention = Literal["paper", "reference"]
NegativeMode = Literal["learned", "user", "both"]
NEGATIVE_MODES: tuple[NegativeMode, ...] = ("learned", "user", "both")
StepCallback = Callable[[int, int, torch.Tensor], "bool | None"]
TARGET_LOGIT = 8.0  # a chosen target's centroids: sigmoid(8) ~ 1 inside, sigmoid(-16) ~ 1e-7 outside


class Cancelled(LGrasp6DError):
    """Sampling was stopped by its cancel event or by a callback returning False."""


@dataclass(frozen=True)
class Schedule:
    """Linear-beta schedule, float64 tensors of length T + 1 indexed by the diffusion step t."""

    T: int
    betas: torch.Tensor
    alphas: torch.Tensor
    alpha_bars: torch.Tensor
    convention: Convention

    @classmethod
    def linear(
        cls, T: int = 200, beta_1: float = 1e-4, beta_T: float = 0.02, convention: Convention = "paper"
    ) -> Schedule:
        """The schedule of the paper (``"paper"``) or exactly the reference code's (``"reference"``)."""
        if T < 1:
            raise InputError(f"T must be >= 1, got {T}")
        steps = torch.arange(T + 1, dtype=torch.float64)
        if convention == "reference":
            betas = beta_1 + (beta_T - beta_1) * steps / T
            alphas = 1 - betas
            alpha_bars = torch.cumsum(torch.log(alphas), 0).exp()
        elif convention == "paper":
            betas = torch.zeros(T + 1, dtype=torch.float64)
            betas[1:] = torch.linspace(beta_1, beta_T, T, dtype=torch.float64)
            alphas = 1 - betas
            alpha_bars = torch.cumprod(alphas, 0)  # alpha_0 = 1: alpha_bar_0 = 1
        else:
            raise InputError(f"unknown schedule convention {convention!r} (paper|reference)")
        return cls(T, betas, alphas, alpha_bars, convention)

    def buffers(self) -> dict[str, torch.Tensor]:
        """The reference's seven schedule buffers (``alpha_t`` ... ``mab_over_sqrtmab``), float64 (T + 1,)."""
        sqrtmab = torch.sqrt(1 - self.alpha_bars)
        return {
            "alpha_t": self.alphas,
            "oneover_sqrta": 1 / torch.sqrt(self.alphas),
            "sqrt_beta_t": torch.sqrt(self.betas),
            "alphabar_t": self.alpha_bars,
            "sqrtab": torch.sqrt(self.alpha_bars),
            "sqrtmab": sqrtmab,
            "mab_over_sqrtmab": (1 - self.alphas) / sqrtmab,
        }

    def q_sample(self, g0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """g_t = sqrt(alpha_bar_t) g0 + sqrt(1 - alpha_bar_t) noise (``t`` broadcast over the last axis)."""
        ab = self.alpha_bars.to(g0.device)[t].unsqueeze(-1)
        return (ab.sqrt() * g0 + (1 - ab).sqrt() * noise).to(g0.dtype)


# -- step arithmetic (float64 coefficients, applied to float32 grasps) ----------------------------
def ddpm_step(schedule: Schedule, g_t: torch.Tensor, eps: torch.Tensor, t: int, z: torch.Tensor | None) -> torch.Tensor:
    """g_{t-1} = (g_t - beta_t / sqrt(1 - alpha_bar_t) eps) / sqrt(alpha_t) + sqrt(beta_t) z (z = 0 at t = 1)."""
    a, ab, b = float(schedule.alphas[t]), float(schedule.alpha_bars[t]), float(schedule.betas[t])
    out = (g_t - (b / (1 - ab) ** 0.5) * eps) / a**0.5
    if t > 1 and z is not None:
        out = out + b**0.5 * z
    return out


def ddim_step(
    schedule: Schedule,
    g_t: torch.Tensor,
    eps: torch.Tensor,
    t: int,
    t_prev: int,
    eta: float = 0.0,
    z: torch.Tensor | None = None,
) -> torch.Tensor:
    """DDIM (Song et al. eq. 12) from t to t_prev; ``t_prev = 0`` lands on alpha_bar = 1 (the clean grasp)."""
    ab = float(schedule.alpha_bars[t])
    ab_prev = 1.0 if t_prev <= 0 else float(schedule.alpha_bars[t_prev])
    g0 = (g_t - (1 - ab) ** 0.5 * eps) / ab**0.5
    sigma = eta * ((1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev)) ** 0.5
    out = ab_prev**0.5 * g0 + max(1 - ab_prev - sigma**2, 0.0) ** 0.5 * eps
    if sigma > 0 and z is not None:
        out = out + sigma * z
    return out


def ddim_timesteps(T: int, steps: int) -> list[int]:
    """``steps`` distinct diffusion steps from T down to 1, evenly spaced."""
    if not 1 <= steps <= T:
        raise InputError(f"DDIM steps must be in 1..{T}, got {steps}")
    if steps == 1:
        return [T]
    grid = torch.linspace(T, 1, steps, dtype=torch.float64).round().long().tolist()
    return sorted(set(grid), reverse=True)


def sampler_times(T: int, sampler: str, steps: int | None = None) -> tuple[int, ...]:
    """The diffusion steps a sampler visits, T down to 1: DDPM all T (``steps`` None or T), DDIM ``steps`` of them.

    ``steps=None`` is :data:`~model.defaults.DEFAULT_STEPS` for DDIM. The one home of the sampler/steps rule.
    """
    if sampler == "ddpm":
        if steps not in (None, T):
            raise InputError(f"DDPM runs all {T} steps (got steps={steps}); use the DDIM sampler for fewer")
        return tuple(range(T, 0, -1))
    if sampler == "ddim":
        steps = DEFAULT_STEPS if steps is None else steps
        if isinstance(steps, bool) or not isinstance(steps, numbers.Integral):
            raise InputError(f"DDIM steps must be an integer in 1..{T}, got {steps!r}")
        return tuple(ddim_timesteps(T, int(steps)))
    raise InputError(f"unknown sampler {sampler!r} (ddpm|ddim)")


def generator_device(generator: torch.Generator | None, device: torch.device) -> torch.device:
    """Where random numbers are drawn: the generator's device, so a seed means the same draws on any device."""
    return generator.device if generator is not None else device


def gaussian(shape: tuple[int, ...], generator: torch.Generator | None, device: torch.device,
             dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Normal noise drawn on the generator's device (so a seed means the same numbers anywhere)."""
    return torch.randn(shape, generator=generator, device=generator_device(generator, device), dtype=dtype).to(device)


# -- sampling -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BranchEmbeddings:
    """The embeddings a guided sampler's branches condition on, computed once per scene-prompt pair."""

    text: torch.Tensor  # (D,)
    negatives: torch.Tensor | None  # (k, D): one branch each; None without NPG
    learned: torch.Tensor | None = None  # (D,): the learned t~ when it is among the negatives (reports)


def branch_embeddings(
    net: LGrasp6DNet,
    context: SceneContext,
    text: torch.Tensor,
    *,
    npg: bool = True,
    negative_mode: NegativeMode = "learned",
    user_negatives: torch.Tensor | None = None,
) -> BranchEmbeddings:
    """Prompt and negative embeddings for one scene (``context.batch == 1``); see the module docstring.

    The settings come resolved (:mod:`model.sampling.plan`): "user" and "both" bring ``user_negatives``.
    """
    text = text.reshape(-1)
    if not npg:
        return BranchEmbeddings(text, None)
    parts, learned = [], None
    if negative_mode in ("learned", "both"):
        learned = net.negative_embedding(context, text.unsqueeze(0))
        parts.append(learned)
    if negative_mode in ("user", "both"):
        parts.append(user_negatives.reshape(-1, text.shape[0]).to(text))
    return BranchEmbeddings(text, torch.cat(parts), None if learned is None else learned[0])


class GuidedEps:
    """The guided noise for one scene: every branch in one batch, combined by the guidance form."""

    def __init__(self, net: LGrasp6DNet, context: SceneContext, branches: BranchEmbeddings, form: GuidanceForm,
                 eps_clip: float | None = None, target: torch.Tensor | None = None):
        self.net, self.context, self.form, self.eps_clip = net, context, form, eps_clip
        text = branches.text.view(1, -1)
        if branches.negatives is None:
            self.texts, self.k = text, 0
        else:  # rows: [prompt dropped (x 0)], prompt, negative_1..k
            self.k = branches.negatives.shape[0]
            rows = [text * 0] if form.needs_null else []
            self.texts = torch.cat(rows + [text, branches.negatives.to(text)])
        # a segmenting network labels the fine centroids once per branch text, not at every step
        segmenting = getattr(net, "segment", False)  # duck-typed noise predictors (tests, analytic models) have none
        self.segment = net.segment_logits(context, self.texts.unsqueeze(0)) if segmenting else None  # (1, branches, m)
        if target is not None and self.segment is not None:  # the prompt's branch grasps the target's centroids only
            row = 1 if self.k and form.needs_null else 0
            self.segment[0, row] = torch.where(target.to(self.segment.device), TARGET_LOGIT, -2 * TARGET_LOGIT)

    def inputs(self, g: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """The network's batch for grasps ``g`` ``(n, 7)``: every branch's copy of them, its text and segmentation."""
        n = g.shape[0]
        branches = self.texts.shape[0]
        text = self.texts.unsqueeze(1).expand(branches, n, -1).reshape(1, branches * n, -1)
        g_all = g.repeat(branches, 1).unsqueeze(0)
        segment = None if self.segment is None else self.segment.repeat_interleave(n, 1)  # (1, branches * n, m)
        return g_all, text, segment

    def finish(self, eps: torch.Tensor, n: int) -> torch.Tensor:
        """The branches' noise ``(branches * n, 7)`` combined by the guidance form, clipped."""
        if self.k:
            parts = eps.split(n)
            e0 = parts[0] if self.form.needs_null else None
            et = parts[1 if self.form.needs_null else 0]
            eps = combine(self.form, e0, et, torch.stack(parts[-self.k:]))
        return eps.clamp(-self.eps_clip, self.eps_clip) if self.eps_clip is not None else eps

    @property
    def one_pass(self) -> bool:
        """Whether the guided noise is one network pass over the branches (not the attention-editing form)."""
        return not (self.k and self.form.edits_attention)

    def __call__(self, g: torch.Tensor, t: int) -> torch.Tensor:
        n = g.shape[0]
        g_all, text, segment = self.inputs(g)
        if not self.one_pass:
            eps = self._where(g_all, t, text, n, segment)
            return eps.clamp(-self.eps_clip, self.eps_clip) if self.eps_clip is not None else eps
        extra = {} if segment is None else {"segment": segment}  # duck-typed predictors take no segment
        return self.finish(self.net.predict_noise(g_all, t, text, self.context, **extra)[0], n)


    def _where(self, g_all: torch.Tensor, t: int, text: torch.Tensor, n: int, segment: torch.Tensor | None) -> torch.Tensor:
        residual, pi = self.net.predict_parts(g_all, t, text, self.context)
        a = pi[0].split(n)  # (n, tokens) per branch: prompt dropped, prompt, negatives
        pi_t = negated_attention(self.form, a[0], a[1], torch.stack(a[2:]))
        g = g_all[:, :n]
        prompt_segment = None if segment is None else segment[:, n:2 * n]
        return self.net.anchor_noise(residual[:, n:2 * n], g, t, pi_t.unsqueeze(0), self.context, prompt_segment)[0]


class SplitEps:
    """Two prompts' guided noise for one sample's rows: rows before ``split`` guided by ``first``, the rest by
    ``second``, in one network pass when both are one pass (two otherwise)."""

    def __init__(self, first: GuidedEps, second: GuidedEps, split: int) -> None:
        self.first, self.second, self.split = first, second, split

    def __call__(self, g: torch.Tensor, t: int) -> torch.Tensor:
        a, b = g[:self.split], g[self.split:]
        if not len(a) or not len(b):
            return (self.first if len(a) else self.second)(g, t)
        if not (self.first.one_pass and self.second.one_pass):
            return torch.cat([self.first(a, t), self.second(b, t)])
        (ga, ta, sa), (gb, tb, sb) = self.first.inputs(a), self.second.inputs(b)
        extra = {} if sa is None or sb is None else {"segment": torch.cat([sa, sb], 1)}
        eps = self.first.net.predict_noise(torch.cat([ga, gb], 1), t, torch.cat([ta, tb], 1), self.first.context,
                                           **extra)[0]
        ea, eb = eps.split([ga.shape[1], gb.shape[1]])
        return torch.cat([self.first.finish(ea, len(a)), self.second.finish(eb, len(b))])


@torch.no_grad()
def sample(
    net: LGrasp6DNet,
    schedule: Schedule,
    context: SceneContext,
    text: torch.Tensor,
    n: int = 64,
    *,
    sampler: Literal["ddpm", "ddim"] = DEFAULT_SAMPLER,
    steps: int | None = None,
    times: Sequence[int] | None = None,
    form: GuidanceForm | None = None,
    npg: bool = True,
    negative_mode: NegativeMode = "learned",
    user_negatives: torch.Tensor | None = None,
    eta: float = 0.0,
    eps_clip: float | None = None,
    generator: torch.Generator | None = None,
    callback: StepCallback | None = None,
    every: int = 1,
    cancel: threading.Event | None = None,
    target: torch.Tensor | None = None,
    rows: tuple[int, int] | None = None,
    second: tuple[int, torch.Tensor] | None = None,
) -> torch.Tensor:
    """Sample ``n`` grasp vectors ``(n, 7)`` for one scene (``context`` from ``net.encode_scene``).

    ``second`` ``(s, text2)``: rows ``s..n-1`` are guided by the prompt ``text2`` instead (its own negative
    branches, the same ``target``), in the same network passes as the rest: a grounded object's candidates drawn
    half with the user's words, half with the neutral prompt, at the cost of one draw.

    ``rows`` ``(a, b)``: only draws ``a..b-1`` of the ``n``, from the same starting noise as all ``n`` would
    (a deterministic sampler, DDIM with ``eta = 0``, then gives those rows exactly as one batch of ``n`` does,
    up to float rounding): a caller can show the first rows' grasps while the rest are drawn.

    ``target`` ``(m,)`` bool over a segmenting network's fine centroids: the object to grasp, as the
    grounding or the user chose it; the prompt's segmentation is replaced by it, so the anchor puts
    grasps on it alone (the diffusion model still draws them; other networks ignore it).

    ``times``: the diffusion steps to visit as a plan resolved them (:mod:`model.sampling.plan`); without
    it, :func:`sampler_times` of ``sampler`` and ``steps`` (DDPM all T; DDIM ``steps``, default
    :data:`~model.defaults.DEFAULT_STEPS`, evenly spaced). ``form`` combines the branches (default:
    ``paper`` at :data:`~model.defaults.DEFAULT_W`; :mod:`model.sampling.guidance`); ``negative_mode``
    "user" and "both" need ``user_negatives``. ``generator`` fixes every random draw: the same seed
    gives the same grasps. ``callback(i, t, g)`` is called after every ``every``-th step (and the last)
    with the step count done, the diffusion step reached and the current grasps; returning False, or
    setting ``cancel``, raises :class:`Cancelled`.
    """
    if context.batch != 1:
        raise InputError(f"sample() takes one scene, the context holds {context.batch}")
    times = list(sampler_times(schedule.T, sampler, steps) if times is None else times)
    device = context.tokens.device
    form = form if form is not None else GuidanceForm()

    def guide(prompt: torch.Tensor) -> GuidedEps:
        return GuidedEps(net, context, branch_embeddings(net, context, prompt.to(device), npg=npg, negative_mode=negative_mode,
                                                         user_negatives=user_negatives), form, eps_clip, target)

    guided: GuidedEps | SplitEps = guide(text)
    g = gaussian((n, GRASP_DIM), generator, device)
    start = 0
    if rows is not None:
        if sampler != "ddim" or eta > 0:
            raise InputError("rows of a sample need a deterministic sampler (DDIM, eta = 0): later steps draw noise")
        g = g[rows[0]:rows[1]]
        n, start = g.shape[0], rows[0]
    if second is not None:
        split = min(max(second[0] - start, 0), n)  # the split among the rows drawn here
        guided = SplitEps(guided, guide(second[1]), split) if split < n else guided
    for i, t in enumerate(times):
        if cancel is not None and cancel.is_set():
            raise Cancelled("sampling cancelled")
        t_next = times[i + 1] if i + 1 < len(times) else 0
        eps = guided(g, t)
        if sampler == "ddpm":
            g = ddpm_step(schedule, g, eps, t, gaussian((n, GRASP_DIM), generator, device) if t > 1 else None)
        else:
            z = gaussian((n, GRASP_DIM), generator, device) if eta > 0 and t_next > 0 else None
            g = ddim_step(schedule, g, eps, t, t_next, eta, z)
        done = i + 1
        if callback is not None and (done % every == 0 or done == len(times)):
            if callback(done, t_next, g.clone()) is False:
                raise Cancelled("sampling cancelled by the progress callback")
    return g
