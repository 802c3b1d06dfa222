"""Where the shipped demo checkpoint is, and the one fallback rule every front end uses to load a model."""

from __future__ import annotations

from pathlib import Path

from model.sampling.detector import Detector
from model.errors import LGrasp6DError

DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[2] / "checkpoints" / "lgrasp6d-minilm.pt"


def resolve_checkpoint(path: str | None) -> Path:
    """``path``, or the shipped default ``checkpoints/lgrasp6d-minilm.pt`` when none is given."""
    if path is not None:
        return Path(path)
    if DEFAULT_CHECKPOINT.is_file():
        return DEFAULT_CHECKPOINT
    raise LGrasp6DError(
        f"no --checkpoint given and no default checkpoint at {DEFAULT_CHECKPOINT}: "
        "train one with `lgrasp6d train` or pass --checkpoint FILE"
    )


def load_detector(checkpoint: str | None, device: str | None) -> tuple[Detector | None, str | None]:
    """The detector, or None and the reason when no checkpoint was named and the default is unusable.

    A checkpoint the user named that fails to load raises: that is an error, not a fallback.
    The viewer and the service still browse and review without a model.
    """
    try:
        return Detector.from_checkpoint(resolve_checkpoint(checkpoint), device=device), None
    except LGrasp6DError as exc:
        if checkpoint:
            raise
        return None, str(exc)
