"""One browser tab's state: its client, the open scene, the current result, and the detection job.

A :class:`ViewerSession` owns what the panels share and publishes every change to them
(:data:`Topic`); panels subscribe and act through its methods, never through one another.
Detection runs on the viewer's compute thread (:mod:`app.viewer.worker`) so the UI stays
responsive; a new request cancels the one in flight (the sampler checks a cancel event every
step) and one compute lock shared by all tabs keeps two from fighting over the CPU cores.
Subscribers are called on the thread that made the change (the compute thread for progress and
results); viser handles may be updated from any thread.
"""

from __future__ import annotations

import logging
import threading
from collections import defaultdict
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Literal

import numpy as np
import viser
from scipy.spatial import cKDTree

from model.geometry.cloud_prep import Workspace
from app.clouds.scene_sources import SceneSource, ViewScene
from app.viewer import worker
from app.viewer.result import DetectSettings, Result, score_result
from model.sampling.detector import Detector, Progress
from model.sampling.diffusion import Cancelled
from model.defaults import TARGET_PROMPT
from model.errors import LGrasp6DError
from model.grounding.ground import Grounding
from model.sampling.pipeline import Delivery, Pipeline
from model.sampling.plan import DetectionPlan

log = logging.getLogger(__name__)

CAMERA_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # x right, z forward -> y, -y (down) -> z
CAMERA_TO_WORLD_WXYZ = (np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0)  # the dataset's camera frame (y down, z forward) turned z-up

Topic = Literal[
    "scene",        # a scene was opened: ViewScene
    "scene_error",  # a scene failed to open: the message
    "focus",        # the object of interest changed: int | None
    "prompt",       # a prompt was asked for (a scene prompt clicked): str
    "job",          # a detection started (True) or ended (False)
    "progress",     # a denoising state: model.sampling.detector.Progress
    "first",        # a detection's first round, checked and ranked, while the rest is drawn: Result (unscored)
    "result",       # a detection finished: Result
    "notice",       # a detection could not start or failed: the message
    "pick",         # a delivered grasp was picked: its index
    "colours",      # another panel colours the delivered grippers: (M, 3) uint8, or None for their check colours
    "labels",       # the Label panel gave the open scene its objects (masks, prompts): the updated ViewScene
    "target",       # the object pointed at (a click or a box) changed: model.grounding.ground.Grounding | None
    "detect",       # a panel asks for a detection with the prompt panel's current settings: None
    "box_drag",     # a panel took the view's box drag (the others let go of it): that panel
]


@dataclass
class _Job:
    settings: DetectSettings
    plan: DetectionPlan  # the settings resolved once, before queueing
    scene: ViewScene
    target: Grounding | None = None  # the object pointed at, grasped whatever the prompt
    cancel: threading.Event = field(default_factory=threading.Event)
    done: Future | None = None
    error: str | None = None


class ViewerSession:
    """The shared state of one viewer tab (or, in tests, of the server itself) and its change feed."""

    def __init__(
        self,
        target: viser.ViserServer | viser.ClientHandle,
        source: SceneSource,
        detector: Detector | None,
        compute_lock: threading.Lock | None = None,
        *,
        detector_error: str | None = None,
        pipeline: Pipeline | None = None,
    ) -> None:
        self.target = target
        self.gui = target.gui
        self.scene_api = target.scene
        self.source = source
        self.detector = detector
        # one pipeline for every tab of a server (its scene-encoding cache is shared); a session alone makes its own
        self.pipeline = pipeline if pipeline is not None else (Pipeline(detector) if detector is not None else None)
        self.detector_error = detector_error
        self.compute_lock = compute_lock or threading.Lock()
        self.workspace = Workspace()
        self.scene: ViewScene | None = None
        self.result: Result | None = None
        self.selected: int | None = None
        self.focus: int | None = None
        self.pointed: Grounding | None = None  # the object the user pointed at (Target panel), grasped whatever the prompt
        self.last_seed = DetectSettings(prompt="").seed  # a scene opened is encoded ahead for it (Pipeline.prepare)
        self._job: _Job | None = None
        self._state_lock = threading.Lock()
        self._subscribers: dict[str, list[Callable[[Any], None]]] = defaultdict(list)
        self.scene_api.add_frame("/world", wxyz=CAMERA_TO_WORLD_WXYZ, show_axes=False)

    # ---------------------------------------------------------------------------- change feed
    def subscribe(self, topic: Topic, callback: Callable[[Any], None]) -> None:
        """Call ``callback(payload)`` on every ``topic`` change, in subscription order."""
        self._subscribers[topic].append(callback)

    def _publish(self, topic: Topic, payload: Any = None) -> None:
        for callback in list(self._subscribers[topic]):
            callback(payload)

    # ---------------------------------------------------------------------------- the client
    @property
    def is_client(self) -> bool:
        """True for a browser tab, False for a session built on the server itself (tests, scripts)."""
        return isinstance(self.target, viser.ClientHandle)

    @property
    def camera(self) -> Any:
        """The tab's camera (the server's initial camera when there is no client)."""
        return self.target.camera if self.is_client else self.target.initial_camera

    def aim_camera(self, eye: np.ndarray, target: np.ndarray) -> None:
        """Put the tab's camera at ``eye`` looking at ``target``, both in the dataset's camera frame."""
        camera = self.camera
        camera.position = tuple(map(float, CAMERA_TO_WORLD @ np.asarray(eye, float)))
        camera.look_at = tuple(map(float, CAMERA_TO_WORLD @ np.asarray(target, float)))

    def notify(self, title: str, body: str, color: str | None = None) -> None:
        """A toast in the browser tab (nothing without a client)."""
        if self.is_client:
            self.target.add_notification(title, body, auto_close_seconds=6.0, color=color)

    def download(self, name: str, data: bytes) -> None:
        """Save a file in the browser's downloads at once (nothing without a client).

        viser's default only offers a link in a notification, which a user must then click again.
        """
        if self.is_client:
            self.target.send_file_download(name, data, save_immediately=True)

    # -------------------------------------------------------------------------------- scenes
    def load_scene(self, scene_id: str, notify: bool = True) -> bool:
        """Open a scene; on a bad file, publish why (and notify) and keep the last scene."""
        self.cancel()
        try:
            scene = self.source.load(scene_id, self.workspace)
        except Exception as exc:  # an unexpected file problem must not take the viewer down either
            if not isinstance(exc, LGrasp6DError):
                log.exception("loading scene %s", scene_id)
            why = str(exc) if isinstance(exc, LGrasp6DError) else f"unexpected {type(exc).__name__}: {exc}"
            self._publish("scene_error", f"**Could not open `{scene_id}`:** {why}")
            if notify:
                self.notify("Scene failed to load", why, color="red")
            return False
        with self._state_lock:
            self.scene, self.result, self.selected, self.pointed = scene, None, None, None
        self._publish("scene", scene)
        self._publish("target", None)
        if self.pipeline is not None:
            # the cloud's grounding proposals and its encoding for the seed last asked for, before the first prompt
            worker.submit(self.pipeline.prepare, scene.points, self.last_seed)
        return True

    def set_workspace(self, workspace: Workspace) -> bool:
        """Re-crop the open user cloud to a new workspace box (kept only when the scene reopens)."""
        previous, self.workspace = self.workspace, workspace
        if self.scene is not None and not self.load_scene(self.scene.id):
            self.workspace = previous
            return False
        return True

    def set_focus(self, obj: int | None) -> None:
        """The object the user is looking at: highlighted, and scored against when no prompt names one."""
        self.focus = obj
        self._publish("focus", obj)

    def set_target(self, mask: np.ndarray | None, source: str = "clicked object") -> None:
        """Grasp the object of ``mask`` (over the shown points) whatever the prompt; None: back to the prompt's grounding."""
        if mask is not None and (self.scene is None or len(mask) != len(self.scene.points)):
            raise LGrasp6DError("a target mask must cover the open scene's points")
        self.pointed = None if mask is None else Grounding.pointed(mask, source)
        self._publish("target", self.pointed)

    def take_box_drag(self, owner: object) -> None:
        """``owner`` now draws boxes with a left drag in the view; every other panel that did lets go."""
        self._publish("box_drag", owner)

    def ask_detect(self) -> None:
        """Ask the prompt panel to detect with its current settings (the target changed)."""
        self._publish("detect")

    def ask_prompt(self, prompt: str) -> None:
        """Ask the prompt panel to run ``prompt`` (a scene prompt was clicked)."""
        self._publish("prompt", prompt)

    # ----------------------------------------------------------------------------- detection
    @property
    def busy_or_shown(self) -> bool:
        """A detection is running or shown: a guidance change re-runs it."""
        return self.result is not None or self._job is not None

    def detect(self, settings: DetectSettings) -> bool:
        """Start a detection (cancelling the one in flight); False, with a published notice, when it cannot start."""
        why = None
        if self.detector is None:
            why = f"**No model loaded:** {self.detector_error}"
        elif self.scene is None:
            why = "**Open a scene first.**"
        elif not settings.prompt and self.pointed is None:
            why = "**Type a prompt** (for example one of the scene prompts), or point at an object (Target)."
        else:
            if not settings.prompt:
                settings = replace(settings, prompt=TARGET_PROMPT)
            try:
                plan = self.pipeline.plan(settings.request())
            except LGrasp6DError as exc:
                why = f"**Cannot detect:** {exc}"
        if why is not None:
            self._publish("notice", why)
            return False
        self.last_seed = settings.seed
        job = _Job(settings, plan, self.scene, self.pointed)
        with self._state_lock:
            if self._job is not None:
                self._job.cancel.set()
            self._job = job
        self._publish("job", True)
        job.done = worker.submit(self._run, job)
        return True

    def cancel(self) -> None:
        """Stop the detection in flight, if any."""
        with self._state_lock:
            job = self._job
        if job is not None:
            job.cancel.set()

    def wait(self, timeout: float = 60.0) -> Result | None:
        """Block until the current job ends (tests, scripts); the finished result or None."""
        with self._state_lock:
            job = self._job
        if job is not None and job.done is not None:
            try:
                job.done.result(timeout)
            except TimeoutError:
                pass
        return self.result

    def _current(self, job: _Job) -> bool:
        return self._job is job and not job.cancel.is_set()

    def _run(self, job: _Job) -> None:
        s = job.settings
        try:
            with self.compute_lock:
                if not self._current(job):
                    return

                def on_step(p: Progress) -> None:
                    if self._current(job):
                        self._publish("progress", p)

                def on_first(early: Delivery) -> None:
                    if self._current(job):
                        self._publish("first", score_result(self.detector, job.scene, s, early, focus=self.focus, quick=True))

                delivery = self.pipeline.run(job.scene.points, job.plan, callback=on_step, every=max(1, job.plan.steps // 10),
                                             cancel=job.cancel, target=job.target, on_first=on_first)
                _ = delivery.segment  # the results panel shows it: computed here, under the lock, on the compute thread
                compare = None
                if s.compare:
                    other = replace(s.request(), npg=not delivery.npg, negatives=(), negative_mode=None)
                    compare = self.pipeline.run(job.scene.points, other, cancel=job.cancel, target=job.target)
                result = score_result(self.detector, job.scene, s, delivery, compare, focus=self.focus)
            with self._state_lock:
                if not self._current(job):
                    return
                self.result, self.selected = result, None
            self._publish("result", result)
        except Cancelled:
            return
        except Exception as exc:  # keep the server up; the user sees what happened
            if isinstance(exc, LGrasp6DError):
                job.error, text = str(exc), f"**Detection failed:** {exc}"
            else:
                log.exception("detection failed")
                job.error = f"{type(exc).__name__}: {exc}"
                text = f"**Detection failed** (internal error): {job.error}"
            if self._job is job:
                self._publish("notice", text)
        finally:
            if self._job is job:
                self._publish("job", False)

    # ---------------------------------------------------------------------------- the result
    def pick(self, index: int | None) -> bool:
        """Pick a delivered grasp (a click on its gripper); False when there is no such grasp."""
        r = self.result
        if r is None or index is None or not 0 <= index < len(r.delivery.widths):
            return False
        self.selected = int(index)
        self._publish("pick", self.selected)
        return True

    def colour_grasps(self, colours: np.ndarray | None) -> None:
        """Colour the delivered grippers (``None``: back to their check colours), e.g. by reachability."""
        self._publish("colours", colours)

    # ------------------------------------------------------------------------------ labelling
    def file_cloud(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The open scene's cloud as its file holds it ``(N0, 6)`` and each shown point's row there (None: no scene).

        Label masks index the file's rows. A dataset scene is shown as stored; a user cloud is cropped
        and resampled when it opens, so its shown points are matched back to their rows (same
        coordinates). Rows that are not finite in the file stay, as NaN.
        """
        scene = self.scene
        if scene is None:
            return None
        if not scene.cropped:
            return scene.points, np.arange(len(scene.points))
        raw = self.source.file_points(scene.id)
        finite = np.flatnonzero(np.isfinite(raw).all(1))
        dist, near = cKDTree(raw[finite, :3]).query(scene.points[:, :3])
        if dist.max(initial=0.0) > 1e-9:
            raise LGrasp6DError(f"{scene.id}: the shown points are not the file's points (did the file change?)")
        return raw, finite[near]

    def relabel(self, masks: dict[int, np.ndarray], prompts: list[str], *, saved_in: Path | None = None) -> None:
        """The open scene's objects are now these (masks over the shown points): scoring uses them from here on.

        ``saved_in`` is where they were written: when that is a dataset source's own folder, the
        source re-lists its files (it caches the listing), so reopening the scene finds them.
        """
        with self._state_lock:
            if self.scene is None:
                return
            self.scene = replace(self.scene, masks=dict(masks), prompts=list(prompts))
        dataset = getattr(self.source, "dataset", None)
        if saved_in is not None and dataset is not None and Path(saved_in).resolve() == Path(self.source.root).resolve():
            dataset.refresh()
        self._publish("labels", self.scene)
