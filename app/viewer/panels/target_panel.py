"""The Target panel: point at the object to grasp, with a click or a box, with or without a prompt.

*Point with* ``click``: a click in the view picks the cloud point nearest the click's ray, and the
object is that point grown to its part (the Label mode's growing: off the table, connected, of
close colour). ``box``: a box dragged in the view (while on, a left drag draws a box rather than
turning the camera), grown to the object it mostly holds. The object becomes the session's target:
every detection from then on grasps it, whatever the prompt says (an empty prompt is allowed), and
the readout says "target: clicked object (812 points)". *Clear target* goes back to the prompt's
own grounding. Opening another scene clears it.
"""

from __future__ import annotations

import threading

import numpy as np
import viser
import viser.transforms as vtf

from annotate.labels.labels import point_on_ray, refine_selection, select_in_rect
from app.viewer.session import CAMERA_TO_WORLD_WXYZ, ViewerSession
from model.errors import LGrasp6DError
from model.geometry.plane import support_plane
from model.grounding.ground import Grounding

OFF, CLICK, BOX = "off", "click", "box"
NODE = "/world/target"
RGB = np.array([255, 60, 200], dtype=np.uint8)
POINT_SIZE = 0.006
NUDGE = 0.002  # m towards the sensor, so the overlay is drawn in front of the cloud's own points
WORLD_R = vtf.SO3(np.asarray(CAMERA_TO_WORLD_WXYZ)).as_matrix()  # the dataset camera frame in the viewer's world


class TargetPanel:
    """Pointing controls for one session: they set the session's target and re-run the shown prompt."""

    def __init__(self, session: ViewerSession) -> None:
        self.session = session
        self._lock = threading.Lock()  # clicks and boxes arrive on viser's thread pool
        self._plane: object = None
        self._node = None
        gui = session.gui
        with gui.add_folder("Target"):
            self.mode = gui.add_dropdown("Point with", (OFF, CLICK, BOX), initial_value=OFF,
                                         hint="click an object, or drag a box around it, to grasp it whatever the prompt")
            self.clear_button = gui.add_button("Clear target", disabled=True)
            self.info = gui.add_markdown("No target: the prompt's object is grasped.")
        self.mode.on_update(lambda _: self._on_mode())
        self.clear_button.on_click(lambda _: self.clear())
        session.subscribe("scene", lambda _: self._scene_opened())
        session.subscribe("target", self._target_changed)
        session.subscribe("box_drag", self._box_drag_taken)

    # ------------------------------------------------------------------------ pointing
    def _on_mode(self) -> None:
        scene_api = self.session.scene_api
        scene_api.remove_click_callback(self._on_click)
        scene_api.remove_rect_select_callback(self._on_rect)
        if self.mode.value == CLICK:
            scene_api.on_click()(self._on_click)
        elif self.mode.value == BOX:
            scene_api.on_rect_select()(self._on_rect)
            self.session.take_box_drag(self)

    def _box_drag_taken(self, owner: object) -> None:
        if owner is not self and self.mode.value == BOX:
            self.mode.value = OFF  # fires _on_mode, which lets go of the box drag

    def _on_click(self, event: viser.SceneClickEvent) -> None:
        self.click(event.ray_origin, event.ray_direction)

    def _on_rect(self, event: viser.SceneRectSelectEvent) -> None:
        self.box(event.screen_min, event.screen_max, event.client.camera)

    def click(self, ray_origin, ray_direction) -> int:
        """A click's ray in the viewer's world: the object it hits becomes the target; its points (0: none hit)."""
        scene = self.session.scene
        if scene is None:
            return 0
        origin = WORLD_R.T @ np.asarray(ray_origin, dtype=np.float64)  # world -> the dataset camera frame
        direction = WORLD_R.T @ np.asarray(ray_direction, dtype=np.float64)
        hit = point_on_ray(scene.points[:, :3], origin, direction)
        if hit is None:
            self.info.content = "**The click hit no point of the cloud.**"
            return 0
        seed = np.zeros(len(scene.points), bool)
        seed[hit] = True
        return self._point(seed, "clicked object")

    def box(self, screen_min, screen_max, camera) -> int:
        """A box dragged in the view through ``camera`` (``wxyz``, ``position``, ``fov``, ``aspect``): its object is the target."""
        scene = self.session.scene
        if scene is None:
            return 0
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = vtf.SO3(np.asarray(camera.wxyz)).as_matrix(), np.asarray(camera.position)
        picked = select_in_rect(scene.points[:, :3] @ WORLD_R.T, T, float(camera.fov), float(camera.aspect), screen_min, screen_max)
        if not picked.any():
            self.info.content = "**The box holds no point of the cloud.**"
            return 0
        return self._point(picked, "boxed object")

    def _point(self, picked: np.ndarray, source: str) -> int:
        with self._lock:
            points = self.session.scene.points
            if self._plane is None:
                self._plane = support_plane(points)
            mask = refine_selection(points, picked, "grow", plane=self._plane)
            if not mask.any():
                self.info.content = "**Only table there:** point at an object."
                return 0
            try:
                self.session.set_target(mask, source)
            except LGrasp6DError as exc:
                self.info.content = f"**{exc}**"
                return 0
        self.session.ask_detect()
        return int(mask.sum())

    def clear(self) -> None:
        """Back to the prompt's own grounding (re-runs the shown prompt)."""
        if self.session.pointed is not None:
            self.session.set_target(None)
            if self.session.result is not None:
                self.session.ask_detect()

    # --------------------------------------------------------------------------- display
    def _scene_opened(self) -> None:
        self._plane = None

    def _target_changed(self, target: Grounding | None) -> None:
        self.clear_button.disabled = target is None
        self.info.content = ("No target: the prompt's object is grasped." if target is None
                             else f"**{target.readout('')}**: grasped whatever the prompt says")
        scene = self.session.scene
        if target is None or scene is None:
            self.session.scene_api.remove_by_name(NODE)
            self._node = None
            return
        xyz = scene.points[target.mask, :3]
        xyz = xyz * (1.0 - NUDGE / np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), NUDGE * 2))
        self._node = self.session.scene_api.add_point_cloud(
            NODE, xyz.astype(np.float32), np.broadcast_to(RGB, (len(xyz), 3)).copy(), point_size=POINT_SIZE,
            point_shape="rounded", precision="float32")
