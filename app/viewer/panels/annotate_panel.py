"""The viewer's Annotate mode: review lifted grasps, most doubtful first, decisions stored at once.

Shown when the dataset has a review store (``DATASET/review.sqlite`` from ``lgrasp6d lift``, or
``--store``). In the default order, **doubt, all scenes**, the panel steps through the review
queue of :mod:`annotate.review.review_queue` (the grasps the filters passed, most doubtful first, across
scenes; ``lgrasp6d review --queue`` prints the same one), says why each is doubtful, and frames
the camera on it in a close-up; "doubt, scene by scene" goes scene after scene through bands of doubt
(every scene's grasps of doubt 0.9 and more, then 0.5 to 0.9, ...: one scene load per scene and band); "doubt, this
scene" keeps to the open scene, and "object, by index" is the object-by-object order of before. Keys (viser commands): A accept, R reject,
N / → next, P / ← previous, U undo. Once an object's doubtful part is decided, "accept the rest of
this object" takes its waiting grasps when the errors expected among them are below 1 %.
Grasps are drawn in their status colours; bulk "accept all auto-ok" / "reject all
auto-rejected" act on the object's grasps in the current filter. Every decision is committed to SQLite when it is made;
a decision made on a stale view (another tab decided that grasp since) is refused with who and
when, and the view reloads.
"""

from __future__ import annotations

import getpass
import time

import numpy as np

from annotate.doubt.doubt_features import grasp_centres
from annotate.review.review_queue import store_errors_left
from annotate.review.review_store import ACCEPTED, AUTO_OK, AUTO_REJECTED, REJECTED, GraspReview, ReviewError, ReviewStore
from app.clouds.scene_sources import ViewScene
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
ALL_SCENES, THIS_SCENE, BY_INDEX = "doubt, all scenes", "doubt, this scene", "object, by index"
SCENE_BY_SCENE = "doubt, scene by scene"  # scene after scene within bands of doubt (ReviewStore.waiting by="scene")
ORDERS = (ALL_SCENES, SCENE_BY_SCENE, THIS_SCENE, BY_INDEX)
ACROSS_SCENES = (ALL_SCENES, SCENE_BY_SCENE)
NODE = "/world/annotate/grasps"
CLOSE_UP = (0.30, 0.15)  # m: the camera beside the gripper's plane and back along its approach
QUEUE_WINDOW = 2000  # waiting grasps a doubt order reads at a time (the store may hold millions)
KEYS = {"accept": ("A",), "reject": ("R",), "next": ("N", "arrowright"), "previous": ("P", "arrowleft"), "undo": ("U",)}


class AnnotatePanel:
    """Review controls for one viewer session."""

    def __init__(self, session: ViewerSession, store: ReviewStore) -> None:
        self.session = session
        self.store = store
        self.rows: list[GraspReview] = []  # the grasps in the current order and filter, as last loaded
        self.cursor: int | None = None  # position in ``rows``
        self.shown_at: float | None = None  # perf_counter when the current grasp was last drawn
        self._following = False  # opening a scene to show a queued grasp: keep the queue as it is
        self.grippers = GripperNode(session.scene_api, NODE, on_click=self._clicked)
        gui = session.gui
        with gui.add_folder("Annotate") as self.folder:
            self.reviewer = gui.add_text("Reviewer", initial_value=_login())
            self.order = gui.add_dropdown("Order", ORDERS, initial_value=ALL_SCENES)
            self.object = gui.add_dropdown("Object", ["(none)"])
            self.filter = gui.add_dropdown("Show", FILTERS, initial_value="all")
            self.info = gui.add_markdown("")
            self.prev_button = gui.add_button("◀ Previous grasp (P)")
            self.next_button = gui.add_button("Next grasp ▶ (N)")
            self.accept_button = gui.add_button("Accept (A)", color="green")
            self.reject_button = gui.add_button("Reject (R)", color="red")
            self.accept_rest = gui.add_button("Accept the rest of this object")
            self.accept_all = gui.add_button("Accept all auto-ok")
            self.reject_all = gui.add_button("Reject all auto-rejected")
            self.undo_button = gui.add_button("Undo my last decision (U)")
            self.progress_md = gui.add_markdown("")
        self.order.on_update(lambda _: self.reload())
        self.object.on_update(lambda _: self.reload() if self.order.value == BY_INDEX else None)
        self.filter.on_update(lambda _: self.reload())
        self.prev_button.on_click(lambda _: self.step(-1))
        self.next_button.on_click(lambda _: self.step(+1))
        self.accept_button.on_click(lambda _: self.decide_selected(ACCEPTED))
        self.reject_button.on_click(lambda _: self.decide_selected(REJECTED))
        self.accept_rest.on_click(lambda _: self.accept_rest_of_object())
        self.accept_all.on_click(lambda _: self.decide_all(AUTO_OK, ACCEPTED))
        self.reject_all.on_click(lambda _: self.decide_all(AUTO_REJECTED, REJECTED))
        self.undo_button.on_click(lambda _: self.undo())
        self._bind_keys()
        session.subscribe("scene", self._scene_opened)

    def _bind_keys(self) -> None:
        """The review keys as viser commands (also listed in the command palette, Ctrl/Cmd+K)."""
        actions = {"accept": lambda: self.decide_selected(ACCEPTED), "reject": lambda: self.decide_selected(REJECTED),
                   "next": lambda: self.step(+1), "previous": lambda: self.step(-1), "undo": self.undo}
        self.commands = []
        for name, keys in KEYS.items():
            for key in keys:
                cmd = self.session.gui.add_command(f"Review: {name} ({key})", hotkey=key)
                cmd.on_trigger(lambda _, act=actions[name]: act())
                self.commands.append(cmd)

    # --------------------------------------------------------------------------------- state
    @property
    def scene_id(self) -> str | None:
        """The open scene's id (None before one opens)."""
        return self.session.scene.id if self.session.scene is not None else None

    @property
    def current(self) -> GraspReview | None:
        return self.rows[self.cursor] if self.cursor is not None and self.rows else None

    def _scene_opened(self, scene: ViewScene) -> None:
        """A new scene is open: list its objects that have lifted grasps (and, unless following the queue, reload)."""
        objects = self.store.objects(scene.id)
        prompts = scene.prompts
        labels = [f"{i}: {prompts[i]}" if i < len(prompts) else str(i) for i in objects]
        self.object.options = labels or ["(none)"]
        self.object.value = self.object.options[0]
        if self._following:
            return
        if self.order.value in ACROSS_SCENES and self.rows:
            here = [k for k, g in enumerate(self.rows) if g.scene == scene.id and g.status == AUTO_OK]
            if here and (self.current is None or self.current.scene != scene.id):
                self.cursor = here[0]  # the queue stays; jump to the open scene's most doubtful waiting grasp
            self._draw()
            return
        self.reload()

    def _object(self) -> int | None:
        value = self.object.value
        return None if value == "(none)" else int(value.split(":")[0])

    def _load_rows(self) -> list[GraspReview]:
        mode = self.order.value
        if mode == BY_INDEX:
            obj = self._object()
            return [] if self.scene_id is None or obj is None else self.store.grasps(self.scene_id, obj)
        if mode == THIS_SCENE and self.scene_id is None:
            return []
        scope = self.scene_id if mode == THIS_SCENE else None
        if self.filter.value in ("all", AUTO_OK):  # the head of the queue; decisions made here stay in it (previous, undo)
            return self.store.waiting(scope, limit=QUEUE_WINDOW, by="scene" if mode == SCENE_BY_SCENE else "doubt")
        return self.store.with_status(self.filter.value, scope)

    def reload(self, keep: tuple[str, int, int] | None = None) -> None:
        """Re-read the grasps (everyone's decisions) and redraw; keep grasp ``keep`` (scene, object, index) selected.

        Without ``keep``, the doubt orders start at the first grasp still waiting.
        """
        rows = self._load_rows()
        if self.filter.value != "all":
            rows = [g for g in rows if g.status == self.filter.value]
        self.rows = rows
        keys = [(g.scene, g.obj, g.idx) for g in rows]
        if keep in keys:
            self.cursor = keys.index(keep)
        elif not rows:
            self.cursor = None
        else:
            self.cursor = self._next_waiting(-1) if self.order.value != BY_INDEX else 0
        self._show()

    def _next_waiting(self, start: int) -> int:
        """The first row after ``start`` still waiting for a decision (wrapping); ``start + 1`` when none waits."""
        n = len(self.rows)
        for k in range(1, n + 1):
            if self.rows[(start + k) % n].status == AUTO_OK:
                return (start + k) % n
        return (start + 1) % n

    def queue(self) -> list[tuple[str, int, int]]:
        """The waiting grasps in the panel's order: ``lgrasp6d review --queue`` prints the same list."""
        return [(g.scene, g.obj, g.idx) for g in self.rows if g.status == AUTO_OK]

    # ------------------------------------------------------------------------------- drawing
    def _show(self) -> None:
        """Open the current grasp's scene when it is another one, then draw."""
        g = self.current
        if g is not None and g.scene != self.scene_id:
            self._following = True
            try:
                self.session.load_scene(g.scene, notify=False)
            finally:
                self._following = False
        self._draw()

    def _visible(self) -> list[int]:
        """Positions of the rows drawn: every row when by index; in a doubt order the current grasp alone
        (a close-up of one gripper, not lost among the object's other labels)."""
        g = self.current
        if self.order.value == BY_INDEX or g is None:
            return list(range(len(self.rows)))
        return [self.cursor] if g.scene == self.scene_id else []

    def _draw(self) -> None:
        if not self.rows:
            self.grippers.remove()
            empty = self.order.value != BY_INDEX or self._object() is None
            self.info.content = "Nothing waits for review here." if empty else f"No grasps with status {self.filter.value}."
            self._progress()
            return
        self._drawn = self._visible()
        if not self._drawn:
            self.grippers.remove()
            self._describe()
            self._progress()
            return
        rows = [self.rows[k] for k in self._drawn]
        poses = np.stack([g.pose for g in rows])
        widths = np.array([max(g.width, 1e-3) for g in rows])
        colours = np.array([STATUS_COLOURS[g.status] for g in rows], dtype=np.uint8)
        if self.cursor in self._drawn:
            colours[self._drawn.index(self.cursor)] = SELECTED
        self.grippers.show(poses, widths, colours)
        self._describe()
        self._progress()
        self._close_up()
        self.shown_at = time.perf_counter()

    def _close_up(self) -> None:
        """Aim the camera at the current grasp from beside the gripper's plane, close, so no other model (the arm) hides it."""
        g = self.current
        if g is None or not np.isfinite(g.pose).all():
            return
        centre = grasp_centres(g.pose[None])[0]
        side, back = CLOSE_UP
        eye = centre + side * g.pose[:3, 1] - back * g.pose[:3, 2] - 0.05 * np.array([0.0, 1.0, 0.0])  # a little above
        self.session.aim_camera(eye, centre)

    def _describe(self) -> None:
        g = self.current
        if g is None:
            self.info.content = ""
            return
        why = f" (machine: {g.reason})" if g.reason else ""
        by = f" · by {g.reviewer}" if g.reviewer else ""
        doubt = f" · doubt **{g.doubt:.2f}**" if g.doubt is not None else ""
        reasons = "  \n" + "; ".join(g.reasons) if g.reasons and g.status != AUTO_REJECTED else ""
        where = f"`{g.scene}` object {g.obj} · " if self.order.value != BY_INDEX else ""
        done = "**Queue done:** every grasp here is decided.  \n" if self.order.value != BY_INDEX and not self.queue() else ""
        self.info.content = done + (
            f"{where}**Grasp {g.idx}** ({self.cursor + 1} of {len(self.rows)}) · **{g.status}**{why}{by}{doubt} · "
            f"width {g.width * 1000:.1f} mm{reasons}"
        )

    def _progress(self) -> None:
        if self.scene_id is None and not self.rows:
            self.progress_md.content = ""
            return
        overall = self.store.progress()
        doubt_order = self.order.value != BY_INDEX
        left = store_errors_left(self.store, self.scene_id if self.order.value == THIS_SCENE else None) if doubt_order else None
        lines = [f"all scenes: {overall['reviewed']} / {overall['total']} reviewed "
                 f"(accepted {overall[ACCEPTED]}, rejected {overall[REJECTED]})"]
        if left is not None:
            lines.append(f"this queue: {left.waiting} waiting, about **{left.expected:.1f}** wrong labels expected among them")
        g = self.current
        if g is not None:
            obj = store_errors_left(self.store, g.scene, g.obj) if doubt_order else None
            if obj is not None:
                verdict = "accept the rest: yes" if obj.accept_rest_ok else "keep reviewing"
                lines.append(f"this object: {obj.waiting} waiting, {100 * obj.share:.1f}% expected wrong ({verdict})")
            self.accept_rest.disabled = obj is None or not obj.accept_rest_ok
        self.progress_md.content = "  \n".join(lines)

    # ------------------------------------------------------------------------------- actions
    def _clicked(self, instance: int | None) -> None:
        """A click on a drawn gripper (its position among those drawn)."""
        drawn = getattr(self, "_drawn", [])
        if instance is not None and 0 <= instance < len(drawn):
            self.select(drawn[instance])

    def select(self, position: int | None) -> None:
        """Select the ``position``-th grasp of the current order."""
        if position is None or not 0 <= position < len(self.rows):
            return
        self.cursor = int(position)
        self._show()

    def step(self, delta: int) -> None:
        """Select the previous (-1) / next (+1) grasp, wrapping around."""
        if self.rows:
            self.cursor = ((self.cursor or 0) + delta) % len(self.rows)
            self._show()

    def _decide(self, rows: list[GraspReview], status: str) -> bool:
        if not rows:
            return False
        try:
            self.store.decide(
                rows[0].scene, rows[0].obj, [g.idx for g in rows], status, self.reviewer.value,
                expected={g.idx: g.decision_id for g in rows},
            )
        except ReviewError as exc:
            self.reload(keep=(rows[0].scene, rows[0].obj, rows[0].idx))  # show what is stored now, then say why
            self.info.content = f"**Not recorded:** {exc}  \n{self.info.content}"
            return False
        return True

    def _refresh(self, positions: list[int]) -> None:
        """Re-read only these rows from the store (a decision changed them); the order stays."""
        for k in positions:
            g = self.rows[k]
            self.rows[k] = self.store.grasp(g.scene, g.obj, g.idx)

    def decide_selected(self, status: str) -> bool:
        """Accept / reject the selected grasp and move on (in a doubt order: to the next grasp still waiting)."""
        g = self.current
        if g is None or not self._decide([g], status):
            return False
        if self.filter.value != "all" or self.order.value == BY_INDEX and len(self.rows) > 1:
            nxt = self.rows[(self.cursor + 1) % len(self.rows)] if len(self.rows) > 1 else g
            self.reload(keep=(nxt.scene, nxt.obj, nxt.idx) if self.filter.value != "all" or nxt.idx != g.idx else None)
            return True
        self._refresh([self.cursor])
        if self.order.value != BY_INDEX:
            if not self.queue() and self.store.waiting(self.scene_id if self.order.value == THIS_SCENE else None, limit=1):
                self.reload()  # this window of the queue is done: read the next one
                return True
            self.cursor = self._next_waiting(self.cursor)
        self._show()
        return True

    def accept_rest_of_object(self) -> int:
        """Accept every waiting grasp of the current grasp's object when < 1 % of them are expected wrong; how many."""
        g = self.current
        if g is None:
            return 0
        left = store_errors_left(self.store, g.scene, g.obj)
        if not left.accept_rest_ok:
            self.info.content = (f"**Not accepted:** {100 * left.share:.1f}% of this object's {left.waiting} waiting grasps "
                                 f"are expected wrong (the bar is 1%); keep reviewing.  \n{self.info.content}")
            return 0
        rest = self.store.waiting(g.scene, g.obj)
        if not self._decide(rest, ACCEPTED):
            return 0
        taken = {(r.scene, r.obj, r.idx) for r in rest}
        self._refresh([k for k, r in enumerate(self.rows) if (r.scene, r.obj, r.idx) in taken])
        self.cursor = self._next_waiting(self.cursor)
        self._show()
        return len(rest)

    def decide_all(self, machine_status: str, status: str) -> int:
        """Give ``status`` to every grasp of the current object whose current status is ``machine_status``; how many."""
        g = self.current
        if g is None:
            return 0
        rows = [r for r in self.store.grasps(g.scene, g.obj) if r.status == machine_status]
        if self.filter.value != "all":
            rows = [r for r in rows if r.status == self.filter.value]
        if not self._decide(rows, status):
            return 0
        self.reload(keep=(g.scene, g.obj, g.idx))
        return len(rows)

    def undo(self) -> None:
        """Take back this reviewer's last decision (in this scene, unless the order spans all scenes) and select it."""
        try:
            g = self.store.undo(self.reviewer.value, None if self.order.value in ACROSS_SCENES else self.scene_id)
        except ReviewError as exc:
            self.info.content = f"**{exc}**"
            return
        self.reload(keep=(g.scene, g.obj, g.idx))


def _login() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return "reviewer"
