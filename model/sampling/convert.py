"""Convert a checkpoint of the reference LGrasp6D implementation (CLIP, 512-D) into ours.

The reference state dict (``../shared/notes/reference-state-dict.txt``) holds the denoiser under
``noise_predictor.`` and seven float64 schedule buffers (``alpha_t`` ... ``mab_over_sqrtmab``).
Our :class:`~model.network.network.LGrasp6DNet` (512) keeps the reference's module names, so the
parameters map one to one by dropping the prefix; the schedule buffers are not parameters here,
they are checked against ``Schedule.linear(200, convention="reference").buffers()`` and recorded
as ``config["schedule"] = "reference"``. The output is our checkpoint with config
``{"dim": 512, "T": 200, "schedule": "reference", "width": "metres"}`` and text encoder ``clip``.

Differences that remain, and how they are handled:

* **Width**: the reference diffuses the raw opening width in metres as the 7th coordinate, we
  diffuse ``2 w / 0.202 - 1``. The weights are not changed; ``"width": "metres"`` tells
  :class:`~model.sampling.detector.Detector` to read the sampled coordinate as metres (it returns vectors
  in our convention). Training on from a converted checkpoint would have to keep metres.
* **Schedule**: the reference's alpha_bar includes alpha_0 (one step off the textbook); kept
  exactly by the ``"reference"`` convention.
* **Grouped-feature order**: our PointNet++ feeds a neighbour's features then its offset from the
  centroid (``cat([features, offset])``, the order of the PointNet++ code the reference builds on),
  so the first 1x1 convolution of each scale (9 = 6 + 3 input channels in ``sa1``) is copied
  unpermuted. Should a reference build concatenate the offset first, its first-layer columns
  would need rolling by 3; nothing in a state dict can tell the two apart.
* **Farthest-point sampling** starts at a random point in both; ours draws it from the
  detector's seeded generator, so converted models are repeatable but not bit-identical to runs
  of the reference.
* **Text features**: the reference's CLIP features are not normalised, nor are ours (``clip``).
* ``num_batches_tracked`` of the BatchNorm layers is copied (unused in eval mode).
"""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from model.io.checkpoint import CheckpointError, save_checkpoint
from model.sampling.diffusion import Schedule
from model.network.network import LGrasp6DNet

PREFIX = "noise_predictor."
T = 200
CONFIG = {"dim": 512, "T": T, "schedule": "reference", "width": "metres"}
TEXT_ENCODER = "clip"
SCHEDULE_BUFFERS = ("alpha_t", "oneover_sqrta", "sqrt_beta_t", "alphabar_t", "sqrtab", "sqrtmab", "mab_over_sqrtmab")


def _state_dict(payload: Any, path: Path) -> dict[str, torch.Tensor]:
    """A bare state dict, or the one under ``state_dict`` / ``model``."""
    if isinstance(payload, dict) and str(payload.get("format", "")).startswith("lgrasp6d-checkpoint"):
        raise CheckpointError(f"{path}: already an LGrasp6D Studio checkpoint; use it as it is")
    if isinstance(payload, dict):
        for key in ("state_dict", "model"):
            if isinstance(payload.get(key), dict):
                payload = payload[key]
                break
    if not isinstance(payload, dict) or not payload or not all(isinstance(v, torch.Tensor) for v in payload.values()):
        raise CheckpointError(f"{path}: not a reference state dict (expected tensors, optionally under 'state_dict' or 'model')")
    out = {}
    for key, value in payload.items():
        key = str(key)
        out[key[len("module.") :] if key.startswith("module.") else key] = value  # saved from DataParallel
    return out


def load_official(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """Read an official ``.pth`` with ``weights_only=True`` (no code runs) and return its state dict."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: file not found")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, zipfile.BadZipFile, ValueError, OSError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(f"{path}: not a readable torch file ({first[:160]})") from None
    return _state_dict(payload, path)


def check_schedule(state: dict[str, torch.Tensor], path: str = "checkpoint") -> None:
    """The seven buffers must be the reference schedule (T = 200): what ``"reference"`` rebuilds."""
    expected = Schedule.linear(T, convention="reference").buffers()
    missing = [k for k in SCHEDULE_BUFFERS if k not in state]
    if missing:
        raise CheckpointError(f"{path}: schedule buffers missing: {', '.join(missing)}")
    for name in SCHEDULE_BUFFERS:
        got = state[name].to(torch.float64).reshape(-1)
        if got.shape != expected[name].shape or not torch.allclose(got, expected[name], rtol=1e-6, atol=1e-9):
            raise CheckpointError(f"{path}: schedule buffer {name!r} is not the reference linear schedule with T = {T}")


def convert_state_dict(state: dict[str, torch.Tensor], path: str = "checkpoint") -> dict[str, torch.Tensor]:
    """Reference names -> ours; every parameter present, none left over, every shape equal."""
    check_schedule(state, path)
    ours = LGrasp6DNet(CONFIG["dim"]).state_dict()
    mapped: dict[str, torch.Tensor] = {}
    unexpected = []
    for key, value in state.items():
        if key in SCHEDULE_BUFFERS:
            continue
        if not key.startswith(PREFIX) or key[len(PREFIX) :] not in ours:
            unexpected.append(key)
            continue
        mapped[key[len(PREFIX) :]] = value
    missing = [PREFIX + k for k in ours if k not in mapped]
    if unexpected or missing:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing (first {missing[0]})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected (first {unexpected[0]})")
        raise CheckpointError(f"{path}: not the reference LGrasp6D layout: {'; '.join(parts)}")
    for key, value in mapped.items():
        if tuple(value.shape) != tuple(ours[key].shape):
            raise CheckpointError(f"{path}: {PREFIX}{key} has shape {tuple(value.shape)}, expected {tuple(ours[key].shape)}")
        mapped[key] = value.detach().to(ours[key].dtype).clone()
    return mapped


def convert_checkpoint(official: str | os.PathLike, out: str | os.PathLike) -> Path:
    """Convert the file ``official`` and write our checkpoint to ``out``; returns ``out``."""
    official = Path(official)
    state = convert_state_dict(load_official(official), str(official))
    net = LGrasp6DNet(CONFIG["dim"])
    net.load_state_dict(state, strict=True)  # the proof that it loads: no missing/unexpected keys
    return save_checkpoint(out, net.state_dict(), CONFIG, TEXT_ENCODER, step=0, extra={"converted_from": official.name})
