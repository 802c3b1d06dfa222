"""One browser tab's viewer: its GUI, its scene nodes, its prompt state and its detection job.

A :class:`ViewerSession` is built per connected client on that client's own GUI and scene
(``client.gui`` / ``client.scene``), so tabs never share prompt state. Tests build one on the
server itself and call the handlers directly (:meth:`load_scene`, :meth:`detect`, :meth:`wait`).

Detection runs on a worker thread so the UI stays responsive. A new request cancels the one in
flight (the sampler checks a cancel event every step); one compute lock shared by all sessions
keeps two tabs from fighting over the CPU cores. Denoising states are drawn every few steps, then
the final grippers are coloured by what they touch and listed best first.
"""

from __future__ import annotations

import io
import json
import logging
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np
import viser

from app import grasp_labels
from app.cloud_prep import Workspace
from app.prompt_match import match_prompt
from app.scene_sources import SceneSource, ViewScene
from annotate.review_store import ReviewStore
from app.viewer import glyphs
from app.ik.robot import Robot
from app.viewer.annotate_panel import AnnotatePanel
from app.viewer.reach_panel import ReachPanel
from model.detector import Detection, Detector, Progress
from model.diffusion import Cancelled
from model.errors import LGrasp6DError
from model.evaluate import detection_metrics
from model.metrics import grasp_landing
from model.defaults import DEFAULT_N, DEFAULT_SAMPLER, DEFAULT_STEPS, DEFAULT_W
from model.pipeline import MIN_HELD_POINTS, Delivery, DetectRequest, Pipeline

log = logging.getLogger(__name__)

POINT_SIZE = 0.004
MAX_LISTED_SCENES = 500
TOP_LISTED = 10
CAMERA_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # x right, z forward -> y, -y (down) -> z
CAMERA_TO_WORLD_WXYZ = (np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0)
HIGHLIGHT = np.array([255, 230, 0], dtype=np.float64)
OBJECT_PALETTE = np.array(
    [[230, 25, 75], [60, 180, 75], [0, 130, 200], [245, 130, 48], [145, 30, 180], [70, 240, 240], [240, 50, 230], [210, 245, 60]],
    dtype=np.float64,
)


@dataclass(frozen=True)
class DetectSettings(DetectRequest):
    """A detection request (every default from ``model.pipeline``) plus the viewer's comparison toggle."""

    compare: bool = False

    def request(self) -> DetectRequest:
        """The pipeline request these settings hold."""
        return DetectRequest(**{f.name: getattr(self, f.name) for f in fields(DetectRequest)})


@dataclass
class Result:
    """A finished detection as shown: the pipeline's delivery (best first), its scoring against masks, this sample's metrics.

    ``checks`` colour the grippers: the pipeline's own checks, plus, where the scene has masks,
    whether each grasp landed on the object the prompt names (scoring only, never ranking).
    """

    settings: DetectSettings
    delivery: Delivery
    checks: grasp_labels.GraspChecks
    metrics: dict[str, Any] = field(default_factory=dict)
    raw_metrics: dict[str, Any] = field(default_factory=dict)
    target: int | None = None
    target_similarity: float | None = None
    negative_nearest: list[tuple[str, float]] = field(default_factory=list)
    compare: Detection | None = None  # the other guidance setting, same seed, when "compare" is on

    @property
    def detection(self) -> Detection:
        """The delivered grasps as a :class:`Detection` (best first)."""
        d = self.delivery
        return Detection(d.poses, d.widths, d.vectors, d.timings["encode"], d.timings["sample"], d.timings["total"], d.raw.negative)

    @property
    def order(self) -> np.ndarray:
        return np.arange(len(self.delivery.widths))  # the pipeline delivers best first

    @property
    def support(self) -> np.ndarray:
        return self.delivery.verdicts.support

    def ranked(self) -> list[dict[str, Any]]:
        """The grasps best first, JSON-ready: rank, pose, width, the pipeline's checks, and the scoring label."""
        return [{**g, "index": g["rank"] - 1, "check": self.checks.label(g["rank"] - 1)} for g in self.delivery.grasps()]


@dataclass
class _Job:
    settings: DetectSettings
    scene: ViewScene
    cancel: threading.Event = field(default_factory=threading.Event)
    done: Future | None = None
    error: str | None = None


# One long-lived worker runs every session's detections (the compute lock serialises them anyway).
# torch sets up its intra-op threads once per calling thread: a fresh thread per detection cost
# 0.2 s each (0.28 s -> 0.48 s for DDIM-20 without NPG, measured). And once a second thread has
# run torch (loading the model counts), every thread's torch work stays slower on this 2-core
# machine (one scene encoding 0.21 s -> 0.30 s, measured): so the model is loaded on this worker
# too (:func:`on_worker`) and no other viewer thread computes.
_WORKER = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lgrasp6d-detect")


def on_worker(fn, *args, **kwargs):
    """Run ``fn`` on the detection worker and return its result (model loading, benchmarks)."""
    return _WORKER.submit(fn, *args, **kwargs).result()


def _is_client(target: Any) -> bool:
    return isinstance(target, viser.ClientHandle)


class ViewerSession:
    """The viewer for one client (or, in tests, for the server itself)."""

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
        self.target = target
        self.gui = target.gui
        self.scene_api = target.scene
        self.source = source
        self.detector = detector
        # one pipeline for every tab of a server (its scene-encoding cache is shared); a session alone makes its own
        self.pipeline = pipeline if pipeline is not None else (Pipeline(detector) if detector is not None else None)
        self.detector_error = detector_error
        self.compute_lock = compute_lock or threading.Lock()
        self.scene: ViewScene | None = None
        self.result: Result | None = None
        self.selected: int | None = None
        self.workspace = Workspace()
        self._state_lock = threading.Lock()
        self._job: _Job | None = None
        self._grasp_handles: dict[str, Any] = {}
        self._ids = source.scene_ids()
        self._vertices, self._faces = glyphs.marker()
        self._building = True
        self._build_gui()
        self._building = False
        self.annotate = AnnotatePanel(self, review_store) if review_store is not None else None
        self.reach = ReachPanel(self, robot, T_base_camera) if robot is not None else None
        # The dataset's camera frame has y down and z forward; the world node turns it z-up for viser.
        self.scene_api.add_frame("/world", wxyz=CAMERA_TO_WORLD_WXYZ, show_axes=False)
        if self._ids:
            first = [initial_scene] if initial_scene in self._ids else []
            for sid in first + self._ids[:20]:  # partial datasets: open the first scene that has a point cloud
                if self.load_scene(sid, notify=False):
                    break
        else:
            self._status("This folder holds no scenes.")

    # ------------------------------------------------------------------------------------- GUI
    def _build_gui(self) -> None:
        gui = self.gui
        with gui.add_folder("Scene") as self.scene_folder:
            self.search = gui.add_text("Search id", initial_value="", hint="filter the scene list by id")
            self.scene_dropdown = gui.add_dropdown("Scene", self._matching("") or ["(none)"])
            self.prev_button = gui.add_button("◀ Previous")
            self.next_button = gui.add_button("Next ▶")
            self.scene_info = gui.add_markdown("")
            self.show_masks = gui.add_checkbox("Colour objects", initial_value=False, hint="tint each object's points by its mask")
            self.object_dropdown = gui.add_dropdown("Object", ["(none)"], hint="highlight an object; its ground truth below")
            self.show_gt = gui.add_checkbox("Ground-truth grasps", initial_value=False)
            self.quick_prompts = gui.add_button_group("Scene prompts", ["(none)"], visible=False)
        with gui.add_folder("Workspace crop", expand_by_default=False, visible=False) as self.crop_folder:
            self.crop_lower = gui.add_vector3("Lower (m)", initial_value=self.workspace.lower, step=0.05)
            self.crop_upper = gui.add_vector3("Upper (m)", initial_value=self.workspace.upper, step=0.05)
            self.crop_apply = gui.add_button("Apply crop")
        with gui.add_folder("Prompt"):
            self.prompt = gui.add_text("Prompt", initial_value="", hint="any text; Enter or Detect runs it")
            self.detect_button = gui.add_button("Detect", color="green", icon=viser.Icon.PLAYER_PLAY)
            self.cancel_button = gui.add_button("Cancel", disabled=True)
            self.progress = gui.add_progress_bar(0.0, visible=False)
            self.n_slider = gui.add_slider("Grasps", min=1, max=256, step=1, initial_value=DEFAULT_N)
            self.sampler = gui.add_dropdown("Sampler", ["ddim", "ddpm"], initial_value=DEFAULT_SAMPLER)
            self.steps = gui.add_slider("DDIM steps", min=1, max=200, step=1, initial_value=DEFAULT_STEPS)
            self.seed = gui.add_number("Seed", initial_value=0, min=0, max=2**31 - 1, step=1)
            self.npg = gui.add_checkbox("Negative guidance", initial_value=self.detector.default_npg if self.detector else True,
                                        hint="the checkpoint's default is what measured better on held-out data")
            self.w = gui.add_slider("w", min=0.0, max=3.0, step=0.05, initial_value=DEFAULT_W)
            self.raw = gui.add_checkbox("Raw samples", initial_value=False,
                                        hint="the diffusion samples as drawn: no checks, repair or ranking (research comparisons)")
            self.compare = gui.add_checkbox("Compare with / without NPG", initial_value=False)
            self.negatives = gui.add_text("Avoid (comma-separated)", initial_value="", hint="named negative prompts")
            self.negative_mode = gui.add_dropdown("Negative", ["learned", "user", "both"], initial_value="learned")
        with gui.add_folder("Results"):
            self.readout = gui.add_markdown("")
            self.grasp_info = gui.add_markdown("")
            self.grasp_list = gui.add_markdown("")
            self.export_json = gui.add_button("Export JSON", disabled=True)
            self.export_npz = gui.add_button("Export NPZ", disabled=True)

        self.search.on_update(lambda _: self._filter_scenes())
        self.scene_dropdown.on_update(lambda _: self._on_scene_picked())
        self.prev_button.on_click(lambda _: self.step_scene(-1))
        self.next_button.on_click(lambda _: self.step_scene(+1))
        self.show_masks.on_update(lambda _: self._draw_points())
        self.object_dropdown.on_update(lambda _: self._on_object_picked())
        self.show_gt.on_update(lambda _: self._draw_ground_truth())
        self.quick_prompts.on_click(lambda ev: self.use_prompt(ev.target.value))
        self.crop_apply.on_click(lambda _: self.apply_crop(tuple(self.crop_lower.value), tuple(self.crop_upper.value)))
        self.prompt.on_update(lambda _: self._on_prompt_edited())
        self.detect_button.on_click(lambda _: self.detect())
        self.cancel_button.on_click(lambda _: self.cancel())
        self.sampler.on_update(lambda _: self._on_sampler())
        for handle in (self.npg, self.w, self.compare, self.raw):
            handle.on_update(lambda _: self._resample())
        self.export_json.on_click(lambda _: self.export("json"))
        self.export_npz.on_click(lambda _: self.export("npz"))

    def _matching(self, query: str) -> list[str]:
        q = query.strip().lower()
        return [i for i in self._ids if q in i.lower()][:MAX_LISTED_SCENES]

    def _notify(self, title: str, body: str, color: str | None = None) -> None:
        if _is_client(self.target):
            self.target.add_notification(title, body, auto_close_seconds=6.0, color=color)

    def _status(self, text: str) -> None:
        self.scene_info.content = text

    # ----------------------------------------------------------------------------------- scenes
    def _filter_scenes(self) -> None:
        matches = self._matching(self.search.value)
        if not matches:
            self._status(f"No scene id contains {self.search.value!r}.")
            return
        self.scene_dropdown.options = matches
        if self.scene_dropdown.value != matches[0] and self.scene_dropdown.value not in matches:
            self.scene_dropdown.value = matches[0]

    def _on_scene_picked(self) -> None:
        if self._building or self.scene_dropdown.value not in self._ids:
            return
        if self.scene is None or self.scene.id != self.scene_dropdown.value:
            self.load_scene(self.scene_dropdown.value)

    def step_scene(self, delta: int) -> None:
        """Previous (-1) / next (+1) scene in the full sorted list."""
        if not self._ids:
            return
        current = self._ids.index(self.scene.id) if self.scene is not None and self.scene.id in self._ids else -1
        self.load_scene(self._ids[(current + delta) % len(self._ids)])

    def load_scene(self, scene_id: str, notify: bool = True) -> bool:
        """Open a scene; on a bad file, say so in the panel (and a notification) and keep the last scene."""
        self.cancel()
        try:
            scene = self.source.load(scene_id, self.workspace)
        except LGrasp6DError as exc:
            self._status(f"**Could not open `{scene_id}`:** {exc}")
            if notify:
                self._notify("Scene failed to load", str(exc), color="red")
            return False
        except Exception as exc:  # an unexpected file problem must not take the viewer down
            log.exception("loading scene %s", scene_id)
            self._status(f"**Could not open `{scene_id}`:** unexpected {type(exc).__name__}: {exc}")
            if notify:
                self._notify("Scene failed to load", f"{type(exc).__name__}: {exc}", color="red")
            return False
        with self._state_lock:
            self.scene = scene
            self.result = None
            self.selected = None
        if scene_id not in self.scene_dropdown.options:
            self.scene_dropdown.options = [scene_id, *self._matching(self.search.value)]
        self._building = True
        self.scene_dropdown.value = scene_id
        objects = [f"{i}: {p}" for i, p in enumerate(scene.prompts)] or [f"{i}" for i in sorted(scene.masks)]
        self.object_dropdown.options = ["(none)", *objects]
        self.object_dropdown.value = "(none)"
        self._building = False
        order = self.quick_prompts.order
        self.quick_prompts.remove()
        with self.scene_folder:
            self.quick_prompts = self.gui.add_button_group(
                "Scene prompts", scene.prompts or ["(none)"], visible=bool(scene.prompts), order=order
            )
        self.quick_prompts.on_click(lambda ev: self.use_prompt(ev.target.value))
        self.crop_folder.visible = scene.cropped
        with_gt = sum(len(g.widths) for g in scene.grasps.values())
        self._status(
            f"`{scene.id}` · {scene.points.shape[0]} points"
            + (f" (from {scene.raw_points} raw, cropped)" if scene.cropped else "")
            + f" · {len(scene.prompts)} prompts · {len(scene.masks)} masks · {with_gt} ground-truth grasps"
        )
        self._clear_grasps()
        self.readout.content = "" if self.detector else f"**No model loaded:** {self.detector_error}"
        self.grasp_info.content = ""
        self.grasp_list.content = ""
        self.export_json.disabled = self.export_npz.disabled = True
        self._draw_points()
        self._draw_ground_truth()
        self._aim_camera()
        if self.annotate is not None:
            self.annotate.scene_changed()
        return True

    def apply_crop(self, lower: tuple[float, float, float], upper: tuple[float, float, float]) -> bool:
        """Re-crop the current user cloud to a new workspace box."""
        try:
            workspace = Workspace(tuple(map(float, lower)), tuple(map(float, upper)))
        except LGrasp6DError as exc:
            self._status(f"**Bad workspace box:** {exc}")
            return False
        previous, self.workspace = self.workspace, workspace
        if self.scene is not None and not self.load_scene(self.scene.id):
            self.workspace = previous
            return False
        return True

    def _aim_camera(self) -> None:
        centre = np.median(self.scene.points[:, :3], 0)
        eye = np.array([0.0, centre[1] - 0.3, 0.0])  # at the sensor, a little above it, looking at the table
        look_at = tuple(map(float, CAMERA_TO_WORLD @ centre))
        position = tuple(map(float, CAMERA_TO_WORLD @ eye))
        camera = self.target.camera if _is_client(self.target) else self.target.initial_camera
        camera.position = position
        camera.look_at = look_at

    def _selected_object(self) -> int | None:
        value = self.object_dropdown.value
        if value == "(none)":
            return None
        return int(value.split(":")[0])

    def _on_object_picked(self) -> None:
        if self._building:
            return
        self._draw_points()
        self._draw_ground_truth()

    def _draw_points(self) -> None:
        if self.scene is None:
            return
        pts = self.scene.points
        rgb = pts[:, 3:6] * 255.0
        if self.show_masks.value:
            for i, mask in self.scene.masks.items():
                m = mask.astype(bool)
                rgb[m] = 0.35 * rgb[m] + 0.65 * OBJECT_PALETTE[i % len(OBJECT_PALETTE)]
        obj = self._selected_object()
        if obj is not None and obj in self.scene.masks:
            m = self.scene.masks[obj].astype(bool)
            rgb[m] = 0.4 * rgb[m] + 0.6 * HIGHLIGHT
        self.scene_api.add_point_cloud(
            "/world/points",
            pts[:, :3].astype(np.float32),
            rgb.clip(0, 255).astype(np.uint8),
            point_size=POINT_SIZE,
            point_shape="rounded",
            precision="float32",
        )

    def _draw_ground_truth(self) -> None:
        obj = self._selected_object()
        name = "/world/grasps/ground_truth"
        if self.scene is None or not self.show_gt.value or obj is None or obj not in self.scene.grasps:
            self.scene_api.remove_by_name(name)
            return
        gt = self.scene.grasps[obj]
        self._put_grasps(name, gt.poses, gt.widths, glyphs.colours(["ground truth"] * len(gt.widths)), clickable=False)

    # ---------------------------------------------------------------------------------- prompts
    def use_prompt(self, prompt: str) -> None:
        """A scene prompt was picked: highlight its object and detect."""
        if self.scene is None or prompt not in self.scene.prompts:
            return
        i = self.scene.prompts.index(prompt)
        self.object_dropdown.value = f"{i}: {prompt}"
        self.prompt.value = prompt  # fires _on_prompt_edited, which detects

    def _on_prompt_edited(self) -> None:
        if not self._building and self.prompt.value.strip():
            self.detect()  # each new value (Enter) starts a detection; it cancels the one still running

    def _on_sampler(self) -> None:
        ddpm = self.sampler.value == "ddpm"
        self.steps.disabled = ddpm
        self.steps.label = "DDPM steps (all T)" if ddpm else "DDIM steps"

    def _resample(self) -> None:
        """NPG, w or compare changed: re-run the last prompt with the same seed, if there was one."""
        if not self._building and (self.result is not None or self._job is not None):
            self.detect()

    def settings(self) -> DetectSettings:
        """The current GUI values as one snapshot."""
        negatives = tuple(p.strip() for p in self.negatives.value.split(",") if p.strip())
        return DetectSettings(
            prompt=self.prompt.value.strip(),
            n=int(self.n_slider.value),
            sampler=self.sampler.value,
            steps=None if self.sampler.value == "ddpm" else int(self.steps.value),
            seed=int(self.seed.value),
            raw=bool(self.raw.value),
            npg=bool(self.npg.value),
            w=float(self.w.value),
            compare=bool(self.compare.value),
            negatives=negatives if self.negative_mode.value != "learned" and self.npg.value else (),
            negative_mode=self.negative_mode.value,
        )

    # -------------------------------------------------------------------------------- detection
    def detect(self, settings: DetectSettings | None = None) -> bool:
        """Start a detection (cancelling the one in flight); False with a message when it cannot start."""
        settings = settings or self.settings()
        if self.detector is None:
            self.readout.content = f"**No model loaded:** {self.detector_error}"
            return False
        if self.scene is None:
            self.readout.content = "**Open a scene first.**"
            return False
        if not settings.prompt:
            self.readout.content = "**Type a prompt** (for example one of the scene prompts)."
            return False
        try:
            self.pipeline.validate(settings.request())
        except LGrasp6DError as exc:
            self.readout.content = f"**Cannot detect:** {exc}"
            return False
        job = _Job(settings, self.scene)
        with self._state_lock:
            if self._job is not None:
                self._job.cancel.set()
            self._job = job
        self.cancel_button.disabled = False
        self.progress.value, self.progress.visible = 0.0, True
        job.done = _WORKER.submit(self._run, job)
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
                total = self.detector.check_request(s.prompt, s.n, s.sampler, s.steps)
                every = max(1, total // 10)

                def on_step(p: Progress) -> None:
                    if self._current(job):
                        self.progress.value = 100.0 * p.done / max(p.total, 1)
                        self._put_grasps("/world/grasps/detected", p.poses, p.widths, glyphs.colours(["denoising"] * len(p.widths)), clickable=False)

                delivery = self.pipeline.run(job.scene.points, s.request(), callback=on_step, every=every, cancel=job.cancel)
                compare = None
                if s.compare:
                    other = replace(s.request(), npg=not delivery.npg, negatives=(), negative_mode=None)
                    compare = self.pipeline.run(job.scene.points, other, cancel=job.cancel)
                result = self._evaluate(job.scene, s, delivery, compare)
            with self._state_lock:
                if self._job is not job or job.cancel.is_set():
                    return
                self.result = result
                self.selected = None
            self._show(result)
        except Cancelled:
            return
        except LGrasp6DError as exc:
            job.error = str(exc)
            if self._job is job:
                self.readout.content = f"**Detection failed:** {exc}"
        except Exception as exc:  # keep the server up; the user sees what happened
            log.exception("detection failed")
            job.error = f"{type(exc).__name__}: {exc}"
            if self._job is job:
                self.readout.content = f"**Detection failed** (internal error): {job.error}"
        finally:
            if self._job is job:
                self.progress.visible = False
                self.cancel_button.disabled = True

    # ------------------------------------------------------------------------------- evaluation
    def _match_target(self, scene: ViewScene, prompt: str) -> tuple[int | None, float | None]:
        """The scene object the prompt names (see :func:`app.prompt_match.match_prompt`), else the picked object."""
        target, similarity = match_prompt(self.detector.text_encoder, prompt, scene.prompts)
        return (target, similarity) if target is not None else (self._selected_object(), None)

    def _negative_nearest(self, scene: ViewScene, negative: np.ndarray | None) -> list[tuple[str, float]]:
        if negative is None or not scene.prompts:
            return []
        emb = self.detector.text_encoder.encode(list(scene.prompts)).numpy()
        emb /= np.linalg.norm(emb, axis=1, keepdims=True) + 1e-12
        sims = emb @ (negative / (np.linalg.norm(negative) + 1e-12))
        return sorted(zip(scene.prompts, map(float, sims)), key=lambda kv: -kv[1])

    def _evaluate(self, scene: ViewScene, s: DetectSettings, out: Delivery, compare: Delivery | None) -> Result:
        """Score the delivery (and its raw sample) against the scene's masks and labels, where it has them."""
        points = scene.points[:, :3]
        target, similarity = self._match_target(scene, s.prompt)
        on_target = on_other = None
        if target is not None and target in scene.masks:
            on_target, on_other = grasp_landing(points, scene.masks, target, out.poses, out.widths)
        checks = grasp_labels.GraspChecks(out.verdicts.collides, on_target, on_other, out.verdicts.held >= MIN_HELD_POINTS)
        kw = dict(gt=scene.grasps.get(target) if target is not None else None, masks=scene.masks, target=target,
                  n_objects=len(scene.prompts) or None)
        metrics = detection_metrics(points, out.poses, out.widths, out.vectors, **kw)
        raw = out.raw_sample
        raw_metrics = metrics if s.raw else detection_metrics(points, raw.poses, raw.widths, raw.vectors, **kw)
        other = None
        if compare is not None:
            other = Detection(compare.poses, compare.widths, compare.vectors, 0.0, 0.0, compare.timings["total"])
        return Result(s, out, checks, metrics, raw_metrics, target, similarity, self._negative_nearest(scene, out.raw.negative), other)

    # ---------------------------------------------------------------------------------- drawing
    def _put_grasps(self, name: str, poses: np.ndarray, widths: np.ndarray, colours: np.ndarray, *, clickable: bool) -> None:
        wxyz, pos, scales = glyphs.instances(poses, widths)
        handle = self._grasp_handles.get(name)
        if handle is not None and not clickable and len(handle.batched_positions) == len(pos):
            with self.target.atomic():
                handle.batched_wxyzs, handle.batched_positions, handle.batched_scales, handle.batched_colors = wxyz, pos, scales, colours
            return
        handle = self.scene_api.add_batched_meshes_simple(
            name,
            self._vertices,
            self._faces,
            batched_wxyzs=wxyz,
            batched_positions=pos,
            batched_scales=scales,
            batched_colors=colours,
            lod="off",
            cast_shadow=False,
            receive_shadow=False,
        )
        self._grasp_handles[name] = handle
        if clickable:
            handle.on_click(lambda ev, which=name: self.select_grasp(ev.instance_index, which))

    def _clear_grasps(self) -> None:
        for name in list(self._grasp_handles):
            self.scene_api.remove_by_name(name)
        self._grasp_handles.clear()

    def _show(self, result: Result) -> None:
        det = result.detection
        labels = [result.checks.label(i) for i in range(len(det.widths))]
        self._put_grasps("/world/grasps/detected", det.poses, det.widths, glyphs.colours(labels), clickable=True)
        if result.compare is not None:
            c = result.compare
            self._put_grasps("/world/grasps/compare", c.poses, c.widths, glyphs.colours(["compare"] * len(c.widths)), clickable=False)
        elif "/world/grasps/compare" in self._grasp_handles:
            self.scene_api.remove_by_name("/world/grasps/compare")
            del self._grasp_handles["/world/grasps/compare"]
        self.readout.content = self._readout(result)
        self.grasp_list.content = self._list(result)
        self.grasp_info.content = "Click a gripper for its pose, width and checks."
        self.export_json.disabled = self.export_npz.disabled = False
        if self.reach is not None:
            self.reach.result_changed(result)

    def recolour_detected(self, colours: np.ndarray | None) -> None:
        """Colour the final grippers (``None``: back to their check colours), e.g. by reachability."""
        handle = self._grasp_handles.get("/world/grasps/detected")
        r = self.result
        if handle is None or r is None:
            return
        if colours is None:
            colours = glyphs.colours([r.checks.label(i) for i in range(len(r.detection.widths))])
        if len(colours) == len(handle.batched_positions):
            handle.batched_colors = colours

    def _readout(self, r: Result) -> str:
        s, out = r.settings, r.delivery
        counts = {k: 0 for k in ("target", "other object", "elsewhere", "free", "empty", "collision")}
        for i in range(len(out.widths)):
            counts[r.checks.label(i)] += 1
        guidance = f"NPG w = {s.w:g}" if out.npg else "no NPG"
        sampler = "DDPM-200" if s.sampler == "ddpm" else f"DDIM-{s.steps or DEFAULT_STEPS}"
        t = out.timings
        repaired = sum(bool(x) for x in out.verdicts.repair)
        if s.raw:
            kind = f"**{len(out.widths)} raw samples** (no checks, repair or ranking)"
        else:
            kind = (f"**{len(out.widths)} grasps delivered** from {len(out.raw.widths)} samples · {out.passed} pass the checks"
                    + (f" · {repaired} repaired" if repaired else "") + f" · ranked by {out.evaluator or 'support'}")
        lines = [
            kind,
            f"{sampler} · {guidance} · seed {s.seed}",
            f"encode {t['encode'] * 1000:.0f} ms · sample {t['sample'] * 1000:.0f} ms · checks {t['check'] * 1000:.0f} ms"
            f" · repair {t['repair'] * 1000:.0f} ms · score {t['score'] * 1000:.0f} ms · total {t['total'] * 1000:.0f} ms",
            " · ".join(f"{k}: {v}" for k, v in counts.items() if v),
        ]
        if r.target is not None:
            how = "" if r.target_similarity in (None, 1.0) else f" (prompt similarity {r.target_similarity:.2f})"
            lines.append(f"scored against object {r.target}{how}")
        names = {"success_rate": "success", "cr_twin": "CR (twin)", "cfr": "CFR", "target_rate": "target", "confusion_rate": "confusion"}
        for label, m in (("delivered", r.metrics), ("raw", r.raw_metrics)):
            if s.raw and label == "delivered":
                continue
            shown = " · ".join(f"{names[k]} {m[k]:.2f}" for k in names if k in m)
            if shown:
                lines.append(f"{label}: {shown}")
        if r.negative_nearest:
            prompt, sim = r.negative_nearest[0]
            lines.append(f"t̃ is nearest to “{prompt}” (cosine {sim:.2f})")
        if r.compare is not None:
            lines.append(f"purple: the same seed {'without' if out.npg else 'with'} NPG")
        return "  \n".join(lines)

    def _list(self, r: Result) -> str:
        out = r.delivery
        v = out.verdicts
        rows = ["| # | check | score | width mm | held | centre (m) |", "|---|---|---|---|---|---|"]
        for i in range(min(TOP_LISTED, len(out.widths))):
            centre = out.poses[i, :3, 3] + out.poses[i, :3, 2] * 0.155
            note = f" ({v.repair[i]})" if v.repair[i] else ""
            rows.append(
                f"| {i + 1} | {r.checks.label(i)}{note} | {v.score[i]:.2f} | {out.widths[i] * 1000:.0f} | {v.held[i]} | "
                f"{centre[0]:+.3f} {centre[1]:+.3f} {centre[2]:+.3f} |"
            )
        return "**Best first**\n\n" + "\n".join(rows)

    def select_grasp(self, index: int | None, which: str = "/world/grasps/detected") -> str:
        """Show one detected grasp's pose, width and checks (a click on its gripper)."""
        r = self.result
        if r is None or index is None or not 0 <= index < len(r.detection.widths):
            return ""
        self.selected = int(index)
        det = r.detection
        pose = det.poses[index]
        rank = int(np.nonzero(r.order == index)[0][0]) + 1
        rows = "  \n".join("`" + "  ".join(f"{v:+.3f}" for v in row) + "`" for row in pose)
        v = r.delivery.verdicts
        text = (
            f"**Grasp {index}** (rank {rank}) · {r.checks.label(index)} · {v.reason(index)} · width {det.widths[index] * 1000:.1f} mm · "
            f"score {v.score[index]:.2f} · support {v.support[index]}  \n{rows}"
        )
        self.grasp_info.content = text
        if self.reach is not None:
            self.reach.grasp_selected(int(index))
        return text

    # ----------------------------------------------------------------------------------- export
    def export_bytes(self, fmt: str) -> tuple[str, bytes]:
        """The ranked grasps as ``(filename, bytes)`` in JSON or NPZ (poses, widths, vectors, order, checks)."""
        r = self.result
        if r is None:
            raise LGrasp6DError("nothing to export yet: run a detection first")
        stem = f"{self.scene.id}-grasps" if self.scene is not None else "grasps"
        det = r.detection
        if fmt == "json":
            payload = {
                "scene": self.scene.id if self.scene else None,
                "settings": asdict(r.settings),
                "evaluator": r.delivery.evaluator,
                "raw_metrics": r.raw_metrics,
                "frame": "camera (x right, y down, z forward), metres",
                "metrics": r.metrics,
                "grasps": r.ranked(),
            }
            return f"{stem}.json", json.dumps(payload, indent=1).encode()
        if fmt == "npz":
            buf = io.BytesIO()
            order = r.order
            np.savez(
                buf,
                poses=det.poses[order],
                widths=det.widths[order],
                vectors=det.vectors[order],
                support=r.support[order],
                score=r.delivery.verdicts.score[order],
                passed=r.delivery.verdicts.passed[order],
                checks=np.array([r.checks.label(int(i)) for i in order]),
            )
            return f"{stem}.npz", buf.getvalue()
        raise LGrasp6DError(f"unknown export format {fmt!r} (json or npz)")

    def export(self, fmt: str) -> tuple[str, bytes] | None:
        """Send the ranked list to the browser as a download."""
        try:
            name, data = self.export_bytes(fmt)
        except LGrasp6DError as exc:
            self.grasp_info.content = f"**Export failed:** {exc}"
            return None
        if _is_client(self.target):
            self.target.send_file_download(name, data)
        return name, data

