"""The viewer's Annotate mode: review lifted grasps of a scene object by object, decisions stored at once.

Shown when the dataset has a review store (``DATASET/review.sqlite`` from ``lgrasp6d lift``, or
``--store``). Grasps are drawn in their status colours; click one (or step with previous/next)
and accept or reject it; bulk "accept all auto-ok" / "reject all auto-rejected" act on the
object's grasps in the current filter. Every decision is committed to SQLite when it is made;
a decision made on a stale view (another tab decided that grasp since) is refused with who and
when, and the view reloads.
"""

from __future__ import annotations

import getpass

import numpy as np

from annotate.review_store import ACCEPTED, AUTO_OK, AUTO_REJECTED, REJECTED, GraspReview, ReviewError, ReviewStore
from app.scene_sources import ViewScene
from app.viewer.gripper_nodes import GripperNode
from app.viewer.session import ViewerSession

STATUS_COLOURS = {
    AUTO_OK: (150, 220, 150),
    AUTO_REJECTED: (170, 120, 120),
    ACCEPTED: (20, 200, 60),
    REJECTED: (230, 40, 40),
}
SELECTED = (255, 255, 255)
FILTERS = ("all", AUTO_OK, AUTO_REJECTED, ACCEPTED, REJECTED)
NODE = "/world/annotate/grasps"


class AnnotatePanel:
    """Review controls for one viewer session."""

    def __init__(self, session: ViewerSession, store: ReviewStore) -> None:
        self.session = session
        self.store = store
        self.rows: list[GraspReview] = []  # the object's grasps in the current filter, as last loaded
        self.cursor: int | None = None  # position in ``rows``
        self.grippers = GripperNode(session.scene_api, NODE, on_click=self.select)
        gui = session.gui
        with gui.add_folder("Annotate") as self.folder:
            self.reviewer = gui.add_text("Reviewer", initial_value=_login())
            self.object = gui.add_dropdown("Object", ["(none)"])
            self.filter = gui.add_dropdown("Show", FILTERS, initial_value="all")
            self.prev_button = gui.add_button("◀ Previous grasp")
            self.next_button = gui.add_button("Next grasp ▶")
            self.accept_button = gui.add_button("Accept", color="green")
            self.reject_button = gui.add_button("Reject", color="red")
            self.accept_all = gui.add_button("Accept all auto-ok")
            self.reject_all = gui.add_button("Reject all auto-rejected")
            self.undo_button = gui.add_button("Undo my last decision")
            self.info = gui.add_markdown("")
            self.progress_md = gui.add_markdown("")
        self.object.on_update(lambda _: self.reload())
        self.filter.on_update(lambda _: self.reload())
        self.prev_button.on_click(lambda _: self.step(-1))
        self.next_button.on_click(lambda _: self.step(+1))
        self.accept_button.on_click(lambda _: self.decide_selected(ACCEPTED))
        self.reject_button.on_click(lambda _: self.decide_selected(REJECTED))
        self.accept_all.on_click(lambda _: self.decide_all(AUTO_OK, ACCEPTED))
        self.reject_all.on_click(lambda _: self.decide_all(AUTO_REJECTED, REJECTED))
        self.undo_button.on_click(lambda _: self.undo())
        session.subscribe("scene", self._scene_opened)

    # --------------------------------------------------------------------------------- state
    @property
    def scene_id(self) -> str | None:
        """The open scene's id (None before one opens)."""
        return self.session.scene.id if self.session.scene is not None else None

    def _scene_opened(self, scene: ViewScene) -> None:
        """A new scene is open: list its objects that have lifted grasps."""
        objects = sorted({g.obj for g in self.store.grasps(scene.id)})
        prompts = scene.prompts
        labels = [f"{i}: {prompts[i]}" if i < len(prompts) else str(i) for i in objects]
        self.object.options = labels or ["(none)"]
        self.object.value = self.object.options[0]
        self.reload()

    def _object(self) -> int | None:
        value = self.object.value
        return None if value == "(none)" else int(value.split(":")[0])

    def reload(self, keep: int | None = None) -> None:
        """Re-read the object's grasps (everyone's decisions) and redraw; keep grasp index ``keep`` selected."""
        obj = self._object()
        if self.scene_id is None or obj is None:
            self.rows, self.cursor = [], None
            self._draw()
            return
        rows = self.store.grasps(self.scene_id, obj)
        if self.filter.value != "all":
            rows = [g for g in rows if g.status == self.filter.value]
        self.rows = rows
        indices = [g.idx for g in rows]
        self.cursor = indices.index(keep) if keep in indices else (0 if rows else None)
        self._draw()

    # ------------------------------------------------------------------------------- drawing
    def _draw(self) -> None:
        if not self.rows:
            self.grippers.remove()
            self.info.content = "No lifted grasps here." if self._object() is None else f"No grasps with status {self.filter.value}."
            self._progress()
            return
        poses = np.stack([g.pose for g in self.rows])
        widths = np.array([max(g.width, 1e-3) for g in self.rows])
        colours = np.array([STATUS_COLOURS[g.status] for g in self.rows], dtype=np.uint8)
        if self.cursor is not None:
            colours[self.cursor] = SELECTED
        self.grippers.show(poses, widths, colours)
        self._describe()
        self._progress()

    def _describe(self) -> None:
        if self.cursor is None:
            self.info.content = ""
            return
        g = self.rows[self.cursor]
        why = f" (machine: {g.reason})" if g.reason else ""
        by = f" · by {g.reviewer}" if g.reviewer else ""
        self.info.content = (
            f"**Grasp {g.idx}** ({self.cursor + 1} of {len(self.rows)} shown) · **{g.status}**{why}{by} · "
            f"width {g.width * 1000:.1f} mm"
        )

    def _progress(self) -> None:
        if self.scene_id is None:
            self.progress_md.content = ""
            return
        here, overall = self.store.progress(self.scene_id), self.store.progress()
        self.progress_md.content = (
            f"this scene: {here['reviewed']} / {here['total']} reviewed "
            f"(accepted {here[ACCEPTED]}, rejected {here[REJECTED]})  \n"
            f"all scenes: {overall['reviewed']} / {overall['total']} reviewed"
        )

    # ------------------------------------------------------------------------------- actions
    def select(self, position: int | None) -> None:
        """Select the ``position``-th shown grasp (a click on its gripper)."""
        if position is None or not 0 <= position < len(self.rows):
            return
        self.cursor = int(position)
        self._draw()

    def step(self, delta: int) -> None:
        """Select the previous (-1) / next (+1) shown grasp, wrapping around."""
        if self.rows:
            self.cursor = ((self.cursor or 0) + delta) % len(self.rows)
            self._draw()

    def _decide(self, rows: list[GraspReview], status: str) -> bool:
        if not rows:
            return False
        try:
            self.store.decide(
                rows[0].scene, rows[0].obj, [g.idx for g in rows], status, self.reviewer.value,
                expected={g.idx: g.decision_id for g in rows},
            )
        except ReviewError as exc:
            self.reload(keep=rows[0].idx)  # show what is stored now, then say why nothing was recorded
            self.info.content = f"**Not recorded:** {exc}  \n{self.info.content}"
            return False
        return True

    def decide_selected(self, status: str) -> bool:
        """Accept / reject the selected grasp and move to the next one."""
        if self.cursor is None:
            return False
        g = self.rows[self.cursor]
        if not self._decide([g], status):
            return False
        nxt = self.rows[(self.cursor + 1) % len(self.rows)].idx if len(self.rows) > 1 else g.idx
        self.reload(keep=nxt if self.filter.value != "all" or nxt != g.idx else g.idx)
        return True

    def decide_all(self, machine_status: str, status: str) -> int:
        """Give ``status`` to every shown grasp whose current status is ``machine_status``; how many."""
        rows = [g for g in self.rows if g.status == machine_status]
        if not self._decide(rows, status):
            return 0
        self.reload()
        return len(rows)

    def undo(self) -> None:
        """Take back this reviewer's last decision in the scene and select that grasp."""
        try:
            g = self.store.undo(self.reviewer.value, self.scene_id)
        except ReviewError as exc:
            self.info.content = f"**{exc}**"
            return
        self.reload(keep=g.idx)


def _login() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "reviewer"
