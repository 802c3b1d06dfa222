"""One browser tab of the viewer: a session and the panels around it, in their on-screen order.

This is the only module that knows every panel; the panels know only the session. Tests and
scripts build a tab on the server itself (``ViewerTab(ViewerSession(server, source, detector))``)
and drive the panels' widgets and handlers directly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from annotate.review.review_store import ReviewStore
from app.ik.robot import Robot
from app.viewer.panels.annotate_panel import AnnotatePanel
from app.viewer.panels.label_panel import LabelPanel
from app.viewer.panels.prompt_panel import PromptPanel
from app.viewer.panels.reach_panel import ReachPanel
from app.viewer.panels.results_panel import ResultsPanel
from app.viewer.panels.scene_panel import ScenePanel
from app.viewer.panels.target_panel import TargetPanel
from app.viewer.session import ViewerSession


class ViewerTab:
    """The viewer for one client: scene browser, prompt, results, and (when configured) annotate, label and reachability."""

    def __init__(
        self,
        session: ViewerSession,
        *,
        initial_scene: str | None = None,
        review_store: ReviewStore | None = None,
        robot: Robot | None = None,
        T_base_camera: np.ndarray | None = None,
        labels_root: Path | None = None,
    ) -> None:
        self.session = session
        self.scenes = ScenePanel(session)
        self.prompt = PromptPanel(session)
        self.target = TargetPanel(session)
        self.results = ResultsPanel(session)
        self.annotate = AnnotatePanel(session, review_store) if review_store is not None else None
        self.label = LabelPanel(session, labels_root) if labels_root is not None else None
        self.reach = ReachPanel(session, robot, T_base_camera) if robot is not None else None
        self.scenes.open_first(initial_scene)
