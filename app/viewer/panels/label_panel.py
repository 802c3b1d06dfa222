"""The viewer's Label mode: turn any cloud into a labelled evaluation set (object masks and prompts).

Tick *Select box* and drag a box in the view (viser's rect select; while it is on, a left drag
draws a box instead of turning the camera). The box's points - grown to the object it mostly
holds, cleaned, or as drawn (*Refine*) - make a new object, or are added to or removed from the
chosen one (*Box does*). Type a prompt and *Name* it; *Delete object*, *Undo* (every edit), and
*Save*: ``pc_mask/{scene}_{i}.npy`` + ``grasp_prompt/{scene}.pkl`` + ``labels.json`` under the
labels folder, written as one set (:func:`annotate.labels.label_files.save_labels`). Labelled points are drawn
in their object's colour over the cloud, the last box's points highlighted. Opening a scene loads
its saved labels. Masks index the scene file's own rows (:meth:`ViewerSession.file_cloud`): a
cropped, resampled user cloud is labelled on its shown points and saved over the whole file (each
unshown row takes its nearest shown point's label within 2 cm).
"""

from __future__ import annotations

import getpass
import threading
import time
from pathlib import Path

import numpy as np
import viser
import viser.transforms as vtf

from annotate.labels.labels import LabelError, LabelSet, refine_selection, select_in_rect, spread_labels
from model.geometry.plane import support_plane
from annotate.labels.label_files import load_labels, save_labels
from app.clouds.scene_sources import ViewScene
from app.viewer.session import CAMERA_TO_WORLD_WXYZ, ViewerSession
from model.errors import LGrasp6DError

NEW, ADD, REMOVE = "new object", "add to object", "remove from object"
REFINE = {"grow to the object": "grow", "clean (drop table, keep largest part)": "clean", "box as drawn": "none"}
NONE = "(none)"
NODE = "/world/labels"
POINT_SIZE = 0.0055  # a little larger than the cloud's 4 mm points, so the labelled ones cover them
NUDGE = 0.002  # m towards the sensor, so the overlay is drawn in front of the cloud's own points
HIGHLIGHT = np.array([255, 230, 0], dtype=np.uint8)
WORLD_R = vtf.SO3(np.asarray(CAMERA_TO_WORLD_WXYZ)).as_matrix()  # the dataset camera frame in the viewer's world


class LabelPanel:
    """Label controls for one session; ``labels_root`` is where the labels are read and saved."""

    def __init__(self, session: ViewerSession, labels_root: str | Path) -> None:
        self.session = session
        self.root = Path(labels_root)
        self.labels: LabelSet | None = None  # over the shown points
        self.points: np.ndarray | None = None
        self.rows: np.ndarray | None = None  # each shown point's row in the scene's file
        self.file_points: np.ndarray | None = None
        self.last: np.ndarray | None = None  # the last box's points (highlighted)
        self.saved_at: str | None = None
        self.dirty = False
        self.status = ""
        self._plane: object = "auto"
        self._lock = threading.RLock()  # rect selects and clicks run on viser's thread pool
        self._building = False
        self._node = None
        gui = session.gui
        with gui.add_folder("Label") as self.folder:
            self.select_box = gui.add_checkbox("Select box", initial_value=False,
                                               hint="drag a box in the view; while on, a left drag draws instead of turning the camera")
            self.mode = gui.add_dropdown("Box does", (NEW, ADD, REMOVE), initial_value=NEW)
            self.refine = gui.add_dropdown("Refine", tuple(REFINE), initial_value=next(iter(REFINE)),
                                           hint="grow: the object the box mostly holds, off the table (annotate/labels/labels.py)")
            self.object = gui.add_dropdown("Object", [NONE])
            self.prompt = gui.add_text("Prompt", initial_value="", hint="the object's prompt, e.g. 'grasp the blue mug'")
            self.name_button = gui.add_button("Name")
            self.delete_button = gui.add_button("Delete object", color="red")
            self.undo_button = gui.add_button("Undo")
            self.save_button = gui.add_button("Save", color="green")
            self.show = gui.add_checkbox("Show labels", initial_value=True)
            self.info = gui.add_markdown("")
        self.select_box.on_update(lambda _: self._enable_rect(bool(self.select_box.value)))
        self.object.on_update(lambda _: self._on_object())
        self.name_button.on_click(lambda _: self.name(self.prompt.value))
        self.delete_button.on_click(lambda _: self.delete())
        self.undo_button.on_click(lambda _: self.undo())
        self.save_button.on_click(lambda _: self.save())
        self.show.on_update(lambda _: self._draw())
        session.subscribe("scene", self._scene_opened)
        session.subscribe("box_drag", self._box_drag_taken)

    # ------------------------------------------------------------------------- the scene
    def _scene_opened(self, scene: ViewScene) -> None:
        with self._lock:
            self.labels, self.last, self.dirty, self.saved_at, self._plane = None, None, False, None, "auto"
            self.file_points = self.rows = None
            try:
                self.file_points, self.rows = self.session.file_cloud()
                self.points = scene.points
                saved = load_labels(self.root, scene.id, len(self.file_points))
                self.status = f"Loaded {_count(len(saved), 'saved object')}." if len(saved) else "No saved labels for this scene yet."
            except (LGrasp6DError, OSError) as exc:
                if self.file_points is None:
                    self.status = f"**Cannot label this scene:** {exc}"
                    self._refresh()
                    return
                saved = LabelSet(len(self.file_points))
                self.status = f"**Saved labels not read:** {exc}"
            self.labels = saved.take(self.rows)
            if len(saved):
                self.session.relabel(self._display_masks(), self.labels.prompts)
            self._refresh(select=0 if len(self.labels) else None)

    def _display_masks(self) -> dict[int, np.ndarray]:
        return {i: m for i, m in enumerate(self.labels.masks())}

    # -------------------------------------------------------------------------- selection
    def _enable_rect(self, on: bool) -> None:
        scene_api = self.session.scene_api
        scene_api.remove_rect_select_callback(self._on_rect)
        if on:
            scene_api.on_rect_select()(self._on_rect)
            self.session.take_box_drag(self)

    def _box_drag_taken(self, owner: object) -> None:
        if owner is not self and self.select_box.value:
            self.select_box.value = False  # fires _enable_rect(False): another panel draws the boxes now

    def _on_rect(self, event: viser.SceneRectSelectEvent) -> None:
        self.select_rect(event.screen_min, event.screen_max, event.client.camera)

    def select_rect(self, screen_min, screen_max, camera) -> int:
        """A box dragged in the view (viser's screen coordinates, 0..1, y down) through ``camera``
        (anything with ``wxyz``, ``position``, ``fov`` (vertical, radians) and ``aspect``): applied; points changed."""
        with self._lock:
            if self.labels is None:
                return 0
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = vtf.SO3(np.asarray(camera.wxyz)).as_matrix(), np.asarray(camera.position)
            picked = select_in_rect(self.points[:, :3] @ WORLD_R.T, T, float(camera.fov), float(camera.aspect), screen_min, screen_max)
            note = {"tool": "viewer box", "screen": [list(map(float, screen_min)), list(map(float, screen_max))],
                    "camera": {"wxyz": list(map(float, camera.wxyz)), "position": list(map(float, camera.position)),
                               "fov": float(camera.fov), "aspect": float(camera.aspect)}}
            return self.apply(picked, note)

    def apply(self, picked: np.ndarray, note: dict | None = None) -> int:
        """Refine a selection of shown points and do what *Box does* says with it; how many points changed."""
        with self._lock:
            if self.labels is None:
                return 0
            how, mode, obj = REFINE[self.refine.value], self.mode.value, self._object()
            if how != "none" and isinstance(self._plane, str):
                self._plane = support_plane(self.points)
            mask = refine_selection(self.points, picked, how, plane=self._plane)
            note = {**(note or {}), "refine": how, "mode": mode, "selected": int(np.sum(picked))}
            try:
                if mode == NEW:
                    if not mask.any():
                        raise LabelError(f"no points left of the {int(np.sum(picked))} in the box after '{how}' (only table?)")
                    obj = self.labels.add(mask, self.prompt.value.strip(), note=note)
                    changed = int(mask.sum())
                elif obj is None:
                    raise LabelError("choose an object to add to or remove from")
                elif mode == ADD:
                    changed = self.labels.extend(obj, mask, note=note)
                else:
                    changed = self.labels.remove_points(obj, mask, note=note)
            except LabelError as exc:
                self.status = f"**{exc}**"
                self._refresh()
                return 0
            self.last, self.dirty = mask, True
            self.status = f"Box: {int(np.sum(picked))} points, {int(mask.sum())} after '{how}'; {changed} changed ({mode})."
            self._refresh(select=obj)
            return changed

    # ---------------------------------------------------------------------------- edits
    def _object(self) -> int | None:
        value = self.object.value
        return None if value == NONE else int(value.split(":")[0])

    def _on_object(self) -> None:
        if self._building or self.labels is None:
            return
        obj = self._object()
        if obj is not None and obj < len(self.labels):
            self.prompt.value = self.labels.prompts[obj]
        self._draw()

    def _edit(self, what, done: str) -> bool:
        with self._lock:
            if self.labels is None:
                return False
            try:
                select = what()
            except LabelError as exc:
                self.status = f"**{exc}**"
                self._refresh()
                return False
            self.dirty, self.last, self.status = True, None, done
            self._refresh(select=select)
            return True

    def _chosen(self) -> int:
        obj = self._object()
        if obj is None:
            raise LabelError("choose an object first")
        return obj

    def name(self, prompt: str) -> bool:
        """Give the chosen object ``prompt``."""
        def go() -> int:
            obj = self._chosen()
            self.labels.rename(obj, prompt.strip())
            return obj
        return self._edit(go, "Named.")

    def delete(self) -> bool:
        """Delete the chosen object (later objects move down one index)."""
        def go() -> int | None:
            obj = self._chosen()
            self.labels.delete(obj)
            return min(obj, len(self.labels) - 1) if len(self.labels) else None
        grasps = self.session.scene is not None and bool(self.session.scene.grasps)
        return self._edit(go, "Deleted." + (" Later objects moved down one index; this scene's grasp/ files keep their"
                                            " numbers." if grasps else ""))

    def undo(self) -> bool:
        """Take back the last edit."""
        def go() -> int | None:
            if not self.labels.undo():
                raise LabelError("nothing to undo")
            return None
        return self._edit(go, "Undone.")

    def save(self) -> bool:
        """Write the scene's labels under the labels folder (masks over the file's rows), as one set."""
        with self._lock:
            scene = self.session.scene
            if self.labels is None or scene is None:
                return False
            source = self.session.source
            entry = {"tool": "lgrasp6d-viewer Label mode", "by": _login(), "source": {"kind": source.kind, "root": str(source.root)},
                     "shown_points": len(self.rows), "cropped": bool(scene.cropped)}
            try:
                save_labels(self.root, scene.id, spread_labels(self.labels, self.rows, self.file_points), manifest_entry=entry)
            except (LGrasp6DError, OSError) as exc:
                self.status = f"**Not saved:** {exc}"
                self._refresh()
                return False
            self.dirty, self.saved_at = False, time.strftime("%H:%M:%S")
            self.status = "Saved."
            self.session.relabel(self._display_masks(), self.labels.prompts, saved_in=self.root)
            self._refresh()
            return True

    # -------------------------------------------------------------------------- drawing
    def _refresh(self, select: int | None = None) -> None:
        labels = self.labels
        options = [f"{i}: {p or '(unnamed)'}" for i, p in enumerate(labels.prompts)] if labels is not None else []
        keep = self._object() if select is None else select
        self._building = True
        self.object.options = options or [NONE]
        self.object.value = options[keep] if keep is not None and keep < len(options) else (options or [NONE])[0]
        self._building = False
        obj = self._object()
        if select is not None and obj is not None:
            self.prompt.value = labels.prompts[obj]
        self._describe()
        self._draw()

    def _describe(self) -> None:
        text = self.status
        if self.labels is not None:
            state = "**unsaved changes**" if self.dirty else (f"saved at {self.saved_at}" if self.saved_at else "as saved")
            text += f"  \n{_count(len(self.labels), 'object')} · {state} · `{self.root}`"
            counts = np.bincount(self.labels.owner + 1, minlength=len(self.labels) + 1)[1:]
            items = [f"- {i}: {p or '*(unnamed)*'} · {n} points" for i, (p, n) in enumerate(zip(self.labels.prompts, counts))]
            text += "\n\n" + "\n".join(items) if items else ""
        self.info.content = text

    def _draw(self) -> None:
        labels = self.labels
        shown = None if labels is None or not self.show.value else (labels.owner >= 0) | (self.last if self.last is not None else False)
        if shown is None or not np.any(shown):
            if self._node is not None:
                self._node.remove()
                self._node = None
            return
        rgb = labels.colours(self.points[:, 3:6])
        if self.last is not None:
            rgb[self.last] = HIGHLIGHT
        xyz = self.points[shown, :3]
        xyz = xyz * (1.0 - NUDGE / np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), NUDGE * 2))
        self._node = self.session.scene_api.add_point_cloud(NODE, xyz.astype(np.float32), rgb[shown], point_size=POINT_SIZE,
                                               point_shape="rounded", precision="float32")


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def _login() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "labeller"
