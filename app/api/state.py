"""What the service serves, built once per process and shared by every request."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from annotate.review.review_store import ReviewStore
from app.api.job_queue import JobQueue
from app.ik.robot import Robot
from app.clouds.scene_sources import SceneSource
from model.sampling.detector import Detector
from model.sampling.pipeline import Pipeline

DEFAULT_MAX_UPLOAD = 50 * 1024 * 1024


@dataclass
class ServiceState:
    """What the service serves; built once by ``lgrasp6d serve`` or the viewer."""

    source: SceneSource
    detector: Detector | None
    detector_error: str | None = None
    store: ReviewStore | None = None
    robot: Robot | None = None
    T_base_camera: np.ndarray | None = None
    export_root: Path | None = None
    token: str | None = None
    max_upload: int = DEFAULT_MAX_UPLOAD
    queue_size: int = 8
    viewer_url: str | None = None
    queue: JobQueue = field(init=False)
    pipeline: Pipeline | None = field(init=False)  # the one detection pipeline, with its scene-encoding cache
    scene_set: frozenset[str] = field(init=False)  # sources list their scenes once, when opened

    def __post_init__(self) -> None:
        self.queue = JobQueue(self.queue_size)
        self.pipeline = Pipeline(self.detector) if self.detector is not None else None
        self.scene_set = frozenset(self.source.scene_ids())
