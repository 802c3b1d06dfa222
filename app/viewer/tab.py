"""One browser tab of the viewer: a session and the panels around it, in their on-screen order.

This is the only module that knows every panel; the panels know only the session. Tests and
scripts build a tab on the server itself (``ViewerTab(server, source, detector)``) and drive the
panels' widgets and handlers directly.
"""

from __future__ import annotations

import threading

import numpy as np
import viser

from annotate.review_store import ReviewStore
from app.ik.robot import Robot
from app.scene_sources import SceneSource
from app.viewer.annotate_panel import AnnotatePanel
from app.viewer.prompt_panel import PromptPanel
from app.viewer.reach_panel import ReachPanel
from app.viewer.results_panel import ResultsPanel
from app.viewer.scene_panel import ScenePanel
from app.viewer.session import ViewerSession
from model.detector import Detector
from model.pipeline import Pipeline


class ViewerTab:
    """The viewer for one client: scene browser, prompt, results, and (when configured) annotate and reachability."""

    def __init__(
        self,
        target: viser.ViserServer | viser.ClientHandle,
        source: SceneSource,
        detector: Detector | None,
        compute_lock: threading.Lock | None = None,
        *,
        detector_error: str | None = None,
        initial_scene: str | None = None,
        review_store: ReviewStore | None = None,
        robot: Robot | None = None,
        T_base_camera: np.ndarray | None = None,
        pipeline: Pipeline | None = None,
    ) -> None:
        self.session = ViewerSession(target, source, detector, compute_lock, detector_error=detector_error, pipeline=pipeline)
        self.scenes = ScenePanel(self.session)
        self.prompt = PromptPanel(self.session)
        self.results = ResultsPanel(self.session)
        self.annotate = AnnotatePanel(self.session, review_store) if review_store is not None else None
        self.reach = ReachPanel(self.session, robot, T_base_camera) if robot is not None else None
        self.scenes.open_first(initial_scene)
