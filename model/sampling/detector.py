"""The grasp detector: a checkpoint loaded once, then a resolved :class:`~model.sampling.plan.DetectionPlan` run per request.

:class:`Detector` loads the network (eval mode), its diffusion schedule, the text encoder the
checkpoint names and the grasp evaluator it may carry, once. :meth:`Detector.run` takes a plan as
:mod:`model.sampling.plan` resolved it (no check is repeated here) and a scene encoded by
:meth:`Detector.encode_scene`, encodes the prompt and the named negatives once and runs the
sampler. :meth:`Detector.detect` is the bare detector's one call: plan, encode, run. What front
ends call is :mod:`model.sampling.pipeline` (checks, repair, ranking) around it.

Defaults (:mod:`model.defaults`): DDIM with ``DEFAULT_STEPS`` steps (the shipped checkpoint's steps
table in MODEL_CARD.md is flat from 10 on); guidance on or off, its form and scale as the checkpoint
records. ``sampler="ddpm"`` is the paper's full setting (all T steps).

Grasp representation: ``config["representation"]`` is ``"se3"`` (the paper's 7-D log, the
default and what official checkpoints use) or ``"centred"`` (rotation vector, closing-volume
centre relative to the scene's mean point ×5, width; :func:`model.geometry.grasp.poses_to_centred`).

Width convention: checkpoints say in ``config["width"]`` what their 7th coordinate means:
``"normalized"`` (ours, ``2 w / 0.202 - 1``) or ``"metres"`` (the reference code diffuses the raw
width; converted official checkpoints). The detector converts the sampled coordinate to metres,
clamps it to the gripper's range [0, 0.2021] m and returns vectors in *our* normalized
convention as the canonical log of the returned poses (|omega| <= pi, what the ground truth
uses), so ``vectors == poses_to_vectors(poses, widths)`` for every checkpoint.

Noise clamp: ``config["eps_clip"]`` (default 1.0, the reference sampler's clamp of the guided
noise to [-1, 1]; ``null`` turns it off). With the clamp, a DDIM trajectory whose initial noise
has a coordinate beyond ±1 cannot reach the data; our own checkpoints are trained and measured
without it (``lgrasp6d train`` writes ``null`` unless ``--eps-clip`` is given).

Default guidance: ``config["sampling"]`` records what the checkpoint's maker measured best on
held-out data: ``npg`` (whether ``detect(npg=None)``, the viewer's checkbox, the API and
``lgrasp6d sample`` guide when not told; a checkpoint without the key guides by default; the
shipped one records guidance on, in the ``cfg`` form at w = 1.5) and ``guidance`` / ``w`` / ``w_neg``, the form and scales that
"NPG on" means for it (:mod:`model.sampling.guidance`; default the paper's form at w = 0.2).

Determinism: one CPU ``torch.Generator`` seeded with ``seed`` drives the farthest-point sampling
start and every sampler draw, so the same seed gives the same grasps (on the same device).
"""

from __future__ import annotations

import functools
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from model.io.checkpoint import CheckpointError, load_checkpoint
from model.sampling.diffusion import Cancelled, NegativeMode, Schedule, sample
from model.defaults import DEFAULT_N, DEFAULT_SAMPLER
from model.errors import InputError, first_line
from model.sampling.guidance import GuidanceForm, guidance_form
from model.sampling.plan import DetectionPlan, ModelTraits, plan_detection, progress_interval, prompt_text
from model.network.evaluator import GraspEvaluator
from model.grounding.matcher import GroundingModel
from model.sampling.carried import carried_parts
from model.geometry.cloud_prep import cloud_digest
from model.geometry.grasp import MAX_WIDTH, REPRESENTATIONS, TRANSLATION_SCALE, centred_to_poses, denormalize_width, normalize_width, poses_to_vectors, vectors_to_poses
from model.network.network import LGrasp6DNet, SceneContext, anchor_mode
from model.network.pointnet2 import SA1
from model.network.text_encoder import DIMS, TextEncoder, default_cache_dir, get_text_encoder

WIDTH_CONVENTIONS = ("normalized", "metres")
SCHEDULES = ("paper", "reference")
MIN_POINTS = SA1[0]  # the first set-abstraction layer samples this many centroids


@dataclass
class Detection:
    """Detected grasps: poses ``(n, 4, 4)`` (camera frame), widths ``(n,)`` m, vectors ``(n, 7)`` (ours)."""

    poses: np.ndarray
    widths: np.ndarray
    vectors: np.ndarray
    encode_s: float
    sample_s: float
    total_s: float
    negative: np.ndarray | None = None  # the learned t~ (D,) this detection steered away from, when used

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: arrays as nested lists."""
        return {
            "poses": self.poses.tolist(),
            "widths": self.widths.tolist(),
            "vectors": self.vectors.tolist(),
            "encode_s": self.encode_s,
            "sample_s": self.sample_s,
            "total_s": self.total_s,
        }

    def save_npz(self, path: str | os.PathLike) -> Path:
        """The ``.npz`` every other command reads grasps from (poses, widths, vectors, timings)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:  # a file object: numpy must not append ".npz" to the name
            np.savez(
                fh,
                poses=self.poses,
                widths=self.widths,
                vectors=self.vectors,
                encode_s=np.float64(self.encode_s),
                sample_s=np.float64(self.sample_s),
                total_s=np.float64(self.total_s),
            )
        return path


@dataclass(frozen=True)
class EncodedScene:
    """A scene encoded once for one seed (see :meth:`Detector.encode_scene`)."""

    key: tuple[str, int]  # (digest of the float32 points, seed)
    context: SceneContext
    generator_state: torch.Tensor
    origin: np.ndarray  # the points' mean, the centred representation's origin
    encode_s: float


@dataclass(frozen=True)
class Progress:
    """An intermediate denoising state handed to the callback: ``done`` of ``total`` steps, at step ``t``."""

    done: int
    total: int
    t: int
    poses: np.ndarray
    widths: np.ndarray
    vectors: np.ndarray


ProgressCallback = Callable[[Progress], "bool | None"]


@functools.lru_cache(maxsize=4)
def _shared_encoder(name: str, device: str, cache_dir: str) -> TextEncoder:
    """One text encoder per (name, device, cache) in a process: loading MiniLM takes seconds."""
    return get_text_encoder(name, cache_dir=cache_dir, device=device)


def _resolve_device(device: str | torch.device | None) -> torch.device:
    if device is None:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise InputError(f"unknown device {device!r} (cpu or cuda)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise InputError("device 'cuda' was asked for but no CUDA GPU is available; use --device cpu")
    if dev.type not in ("cpu", "cuda"):
        raise InputError(f"unsupported device {device!r} (cpu or cuda)")
    return dev


def _check_config(path: Path, config: dict[str, Any], encoder_name: str) -> tuple[int, int, str, str]:
    """The checkpoint config's four fields, checked against each other and the encoder."""
    try:
        dim, T, schedule, width = int(config["dim"]), int(config["T"]), str(config["schedule"]), str(config["width"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: checkpoint config lacks a valid {exc} field (dim, T, schedule, width)") from None
    if schedule not in SCHEDULES:
        raise CheckpointError(f"{path}: unknown schedule {schedule!r} in the checkpoint config ({'|'.join(SCHEDULES)})")
    if width not in WIDTH_CONVENTIONS:
        raise CheckpointError(f"{path}: unknown width convention {width!r} ({'|'.join(WIDTH_CONVENTIONS)})")
    if T < 1:
        raise CheckpointError(f"{path}: checkpoint config has T = {T}")
    if encoder_name not in DIMS:
        raise CheckpointError(f"{path}: unknown text encoder {encoder_name!r} in the checkpoint")
    if DIMS[encoder_name] != dim:
        raise CheckpointError(f"{path}: width {dim} does not match text encoder {encoder_name!r} ({DIMS[encoder_name]}-D)")
    return dim, T, schedule, width


def _check_points(points: Any) -> np.ndarray:
    if not isinstance(points, (np.ndarray, torch.Tensor)):
        raise InputError(f"points must be an (N, 6) array, got {type(points).__name__}")
    arr = np.asarray(points.detach().cpu() if isinstance(points, torch.Tensor) else points)
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise InputError(f"points must be (N, 6) xyz+rgb, got shape {arr.shape}")
    if arr.shape[0] < MIN_POINTS:
        raise InputError(f"a scene needs at least {MIN_POINTS} points, got {arr.shape[0]}")
    if arr.dtype.kind not in "fiu" or not np.isfinite(arr).all():
        raise InputError("points must be finite numbers")
    return arr.astype(np.float32)


class Detector:
    """A loaded checkpoint ready to detect grasps; build it with :meth:`from_checkpoint`."""

    def __init__(
        self,
        net: LGrasp6DNet,
        schedule: Schedule,
        text_encoder: TextEncoder,
        *,
        width_convention: str = "normalized",
        device: torch.device | str = "cpu",
        checkpoint: str | None = None,
        representation: str = "se3",
        eps_clip: float | None = 1.0,
        default_npg: bool = True,
        default_form: GuidanceForm | None = None,
        evaluator: GraspEvaluator | None = None,
        grounding: GroundingModel | None = None,
    ) -> None:
        if width_convention not in WIDTH_CONVENTIONS:
            raise InputError(f"unknown width convention {width_convention!r}")
        if representation not in REPRESENTATIONS:
            raise InputError(f"unknown grasp representation {representation!r} ({'|'.join(REPRESENTATIONS)})")
        if text_encoder.dim != net.dim:
            raise InputError(f"text encoder {text_encoder.name!r} is {text_encoder.dim}-D, the network {net.dim}-D")
        self.device = torch.device(device)
        if net.anchor:
            net.set_schedule(schedule.alpha_bars)
        self.net = net.to(self.device).eval()
        self.schedule = schedule
        self.text_encoder = text_encoder
        self.width_convention = width_convention
        self.representation = representation
        self.eps_clip = eps_clip
        self.default_npg = default_npg  # what detect(npg=None) uses: the checkpoint's measured choice
        self.default_form = default_form or guidance_form()  # what "NPG on" means for this checkpoint
        self.evaluator = evaluator  # the learned grasp evaluator the checkpoint carries, if any
        if evaluator is not None:
            evaluator.net.to(self.device)
        self.grounding = grounding  # the matcher that names the prompt's object among the cloud's proposals, if carried
        self.checkpoint = checkpoint

    @classmethod
    def from_checkpoint(
        cls,
        path: str | os.PathLike,
        device: str | torch.device | None = "cpu",
        text_encoder: TextEncoder | None = None,
    ) -> Detector:
        """Load ``path``; the text encoder is the checkpoint's (cached on disk), or ``text_encoder`` if given.

        ``device=None`` picks CUDA when available. A given encoder must be the one the checkpoint
        was trained with; any problem is one :class:`~model.errors.LGrasp6DError` line.
        """
        path = Path(path)
        dev = _resolve_device(device)
        payload = load_checkpoint(path, text_encoder=None if text_encoder is None else text_encoder.name)
        name = payload["text_encoder"]
        dim, T, schedule_name, width = _check_config(path, payload["config"], name)
        local = bool(payload["config"].get("local_tokens", False))
        try:
            anchor = anchor_mode(payload["config"].get("anchor"))
        except InputError as exc:
            raise CheckpointError(f"{path}: {exc}") from None
        if anchor and (not local or payload["config"].get("representation") != "centred"):
            raise CheckpointError(f"{path}: an anchored checkpoint must have local tokens and the centred representation")
        segment = payload["config"].get("segment", False)
        if not isinstance(segment, bool) or (segment and not anchor):
            raise CheckpointError(f"{path}: segment must be true or false, and true only with an anchor")
        net = LGrasp6DNet(dim, local_tokens=local, anchor=anchor, segment=segment)
        try:
            net.load_state_dict(payload["model"], strict=True)
        except (RuntimeError, KeyError, TypeError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CheckpointError(f"{path}: weights do not fit LGrasp6DNet({dim}) ({first[:200]})") from None
        if text_encoder is None:
            text_encoder = _shared_encoder(name, str(dev), str(default_cache_dir()))
        elif text_encoder.dim != dim:
            raise CheckpointError(f"{path}: the given text encoder is {text_encoder.dim}-D, the checkpoint {dim}-D")
        schedule = Schedule.linear(T, convention=schedule_name)
        representation = str(payload["config"].get("representation", "se3"))
        if representation not in REPRESENTATIONS:
            raise CheckpointError(f"{path}: unknown grasp representation {representation!r} ({'|'.join(REPRESENTATIONS)})")
        eps_clip = payload["config"].get("eps_clip", 1.0)  # 1.0: the reference sampler's clamp
        if eps_clip is not None and not (isinstance(eps_clip, (int, float)) and eps_clip > 0):
            raise CheckpointError(f"{path}: eps_clip must be a positive number or null, got {eps_clip!r}")
        sampling = payload["config"].get("sampling") or {}
        default_npg = sampling.get("npg", True) if isinstance(sampling, dict) else True
        if not isinstance(default_npg, bool):
            raise CheckpointError(f"{path}: sampling.npg must be true or false, got {default_npg!r}")
        try:
            form = guidance_form(sampling.get("guidance"), sampling.get("w"), sampling.get("w_neg"))
        except (InputError, TypeError, ValueError) as exc:
            raise CheckpointError(f"{path}: sampling's guidance does not apply ({first_line(exc)})") from None
        evaluator, grounding = carried_parts(path, payload, dim)
        return cls(net, schedule, text_encoder, width_convention=width, device=dev, checkpoint=str(path),
                   representation=representation, eps_clip=None if eps_clip is None else float(eps_clip),
                   default_npg=default_npg, default_form=form, evaluator=evaluator, grounding=grounding)

    @property
    def traits(self) -> ModelTraits:
        """What this checkpoint fixes about every detection (:func:`model.sampling.plan.plan_detection` reads it)."""
        return ModelTraits(self.schedule.T, self.default_npg, self.default_form, bool(self.net.anchor))

    # -- conversions ------------------------------------------------------------------------------
    def _to_grasps(self, g: torch.Tensor, origin: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sampled vectors in the checkpoint's convention -> (poses, widths m, our vectors)."""
        g = g.detach().to("cpu", torch.float64).numpy()
        if self.representation == "centred":
            poses, metres = centred_to_poses(g, origin)
            widths = np.clip(metres, 0.0, MAX_WIDTH)
            return poses, widths, poses_to_vectors(poses, widths)
        metres = g[:, 6] if self.width_convention == "metres" else denormalize_width(g[:, 6])
        widths = np.clip(metres, 0.0, MAX_WIDTH)
        poses, _ = vectors_to_poses(np.concatenate([g[:, :6], normalize_width(widths)[:, None]], 1))
        return poses, widths, poses_to_vectors(poses, widths)  # canonical log: |omega| <= pi

    # -- encodings --------------------------------------------------------------------------------
    def encode_text(self, prompts: Sequence[str]) -> torch.Tensor:
        """Text embeddings ``(len(prompts), D)`` of the checkpoint's frozen encoder (cached on disk)."""
        with torch.inference_mode():
            return self.text_encoder.encode(list(prompts))

    def encode_scene(self, points: np.ndarray, seed: int = 0) -> EncodedScene:
        """The scene tokens and attention keys/values of ``points`` for a detection seeded with ``seed``.

        The seed draws the farthest-point-sampling start; the generator's state after it is kept,
        so a detection from this encoding draws exactly what one that encodes afresh would.
        """
        pts = _check_points(points)
        start = time.perf_counter()
        generator = torch.Generator(device="cpu").manual_seed(int(seed))
        with torch.inference_mode():
            context = self.net.encode_scene(torch.from_numpy(pts).to(self.device).unsqueeze(0), generator=generator)
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        origin = pts[:, :3].astype(np.float64).mean(0)
        return EncodedScene((cloud_digest(pts), int(seed)), context, generator.get_state(), origin, time.perf_counter() - start)

    def segment(self, points: np.ndarray, prompt: str, *, seed: int = 0, scene: EncodedScene | None = None) -> np.ndarray:
        """Probability ``(N,)`` that each point belongs to the object ``prompt`` names (a segmenting checkpoint only).

        The head labels the 512 fine centroids; a point takes its nearest centroid's probability.
        """
        if not self.net.segment:
            raise InputError("this checkpoint has no segmentation head")
        prompt = prompt_text(prompt)
        pts = _check_points(points)
        if scene is None or scene.key != (cloud_digest(pts), int(seed)):
            scene = self.encode_scene(pts, seed)
        with torch.inference_mode():
            text = self.encode_text([prompt])[0].to(self.device).view(1, 1, -1)
            prob = torch.sigmoid(self.net.segment_logits(scene.context, text))[0, 0].float().cpu()
            centres = scene.context.fine_positions[0].float().cpu() / TRANSLATION_SCALE + torch.from_numpy(scene.origin).float()
            nearest = torch.cdist(torch.from_numpy(pts[:, :3]).float(), centres).argmin(1)
        return prob[nearest].numpy().astype(np.float64)

    # -- detection --------------------------------------------------------------------------------
    def detect(
        self,
        points: np.ndarray,
        prompt: str,
        *,
        n: int = DEFAULT_N,
        sampler: Literal["ddpm", "ddim"] = DEFAULT_SAMPLER,
        steps: int | None = None,
        w: float | None = None,
        npg: bool | None = None,
        form_name: str | None = None,
        w_neg: float | None = None,
        negatives: Sequence[str] = (),
        negative_mode: NegativeMode | None = None,
        seed: int = 0,
        callback: ProgressCallback | None = None,
        every: int = 1,
        cancel: threading.Event | None = None,
        scene: EncodedScene | None = None,
    ) -> Detection:
        """Detect ``n`` grasps of the object ``prompt`` names in ``points`` ``(N, 6)`` (xyz m, rgb 0..1).

        The settings are :func:`~model.sampling.plan.plan_detection`'s (each left out is the
        checkpoint's or :mod:`model.defaults`'); the plan is then run by :meth:`run`. ``scene``: an
        encoding of these points with this seed from :meth:`encode_scene` (any other is ignored), so a
        further prompt on the same scene skips the encoder; the grasps are the same either way.
        """
        plan = plan_detection(self.traits, prompt, samples=n, sampler=sampler, steps=steps, npg=npg, form_name=form_name,
                              w=w, w_neg=w_neg, negatives=tuple(negatives), negative_mode=negative_mode, seed=seed)
        every = progress_interval(every)
        start = time.perf_counter()
        pts = _check_points(points)
        if scene is None or scene.key != (cloud_digest(pts), int(seed)):
            scene = self.encode_scene(pts, seed)  # a stale or foreign encoding is never used
        encoded = time.perf_counter()
        out = self.run(plan, scene, callback=callback, every=every, cancel=cancel)
        return Detection(out.poses, out.widths, out.vectors, encoded - start + out.encode_s, out.sample_s,
                         time.perf_counter() - start, out.negative)

    def run(
        self,
        plan: DetectionPlan,
        scene: EncodedScene,
        *,
        callback: ProgressCallback | None = None,
        every: int = 1,
        cancel: threading.Event | None = None,
        target: torch.Tensor | None = None,
        rows: tuple[int, int] | None = None,
        second: tuple[int, str] | None = None,
    ) -> Detection:
        """Draw ``plan.samples`` grasps for the encoded ``scene`` as ``plan`` says (resolved: nothing is re-checked).

        ``second`` ``(s, prompt)``: grasps ``s..`` are guided by ``prompt`` instead, in the same passes
        (:func:`~model.sampling.diffusion.sample`).

        ``rows`` ``(a, b)``: only grasps ``a..b-1`` of them, the same as in a draw of all (DDIM only; see
        :func:`~model.sampling.diffusion.sample`), so the pipeline can deliver a first round early.

        ``target``: the fine centroids to grasp (:func:`model.sampling.target.centroid_target`), for a segmenting checkpoint.

        ``negatives`` are prompts *not* to grasp, used by ``negative_mode`` ``"user"`` (instead of the
        learned ``t~``) or ``"both"`` (beside it), one branch each; see :mod:`model.sampling.diffusion`.
        ``callback`` receives a :class:`Progress` every ``every`` steps (and after the last); returning
        False or setting ``cancel`` raises :class:`~model.sampling.diffusion.Cancelled`. ``encode_s``
        is the prompt's encoding time (the scene's is the caller's).
        """
        if cancel is not None and cancel.is_set():
            raise Cancelled("detection cancelled")
        start = time.perf_counter()
        embeddings = self.encode_text([plan.prompt, *plan.negatives])
        other = None if second is None else (second[0], self.encode_text([second[1]])[0].to(self.device))
        generator = torch.Generator(device="cpu")
        generator.set_state(scene.generator_state)
        context, origin = scene.context, scene.origin
        encoded = time.perf_counter()
        with torch.inference_mode():
            text = embeddings[0].to(self.device)
            users = embeddings[1:].to(self.device) if plan.negatives else None
            negative = None
            if plan.npg and plan.negative_mode in ("learned", "both"):
                negative = self.net.negative_embedding(context, text.reshape(1, -1))[0].float().cpu().numpy()

            step_callback = None
            if callback is not None:

                def step_callback(done: int, t: int, g: torch.Tensor) -> bool | None:
                    poses, widths, vectors = self._to_grasps(g, origin)
                    return callback(Progress(done, plan.steps, t, poses, widths, vectors))

            g = sample(self.net, self.schedule, context, text, plan.samples, sampler=plan.sampler, times=plan.times,
                       form=plan.form, npg=plan.npg, negative_mode=plan.negative_mode, user_negatives=users,
                       eps_clip=self.eps_clip, generator=generator, callback=step_callback, every=every, cancel=cancel,
                       target=target, rows=rows, second=other)
            poses, widths, vectors = self._to_grasps(g, origin)
        end = time.perf_counter()
        return Detection(poses, widths, vectors, encoded - start, end - encoded, end - start, negative)

