"""The Results panel: the grippers as they denoise and land, the readout, the best-first list, export.

Delivered grippers are coloured by their checks (or by another panel through the session's
``colours`` feed, e.g. reachability), greyed when no object matched the prompt; a click picks one,
and the panel shows its details. "Show target object" marks the object the grasps are for (the
grounded or pointed-at one; else a segmenting checkpoint's head's guess).
"""

from __future__ import annotations

import numpy as np

from app.viewer import glyphs, readouts
from app.viewer.export import export_bytes
from app.viewer.gripper_nodes import GripperNode
from app.viewer.result import Result
from app.viewer.session import ViewerSession
from model.sampling.detector import Progress
from model.errors import LGrasp6DError

CLICK_HINT = "Click a gripper for its pose, width and checks."
SEGMENT_NODE = "/world/segmentation"
SEGMENT_RGB = np.array([255, 0, 200], np.uint8)
SEGMENT_POINT_SIZE = 0.0055  # over the cloud's 4 mm points
NUDGE = 0.002  # m towards the sensor, so the marks sit in front of the points they mark


class ResultsPanel:
    """Results display and export for one session."""

    def __init__(self, session: ViewerSession) -> None:
        self.session = session
        gui = session.gui
        with gui.add_folder("Results"):
            self.readout = gui.add_markdown("")
            self.grasp_info = gui.add_markdown("")
            self.grasp_list = gui.add_markdown("")
            self.show_segment = gui.add_checkbox(
                "Show target object", initial_value=False, disabled=True,
                hint="the object the grasps are for: the one the prompt was grounded in or you pointed at "
                     "(else the segmentation head's points, p > 0.5)")
            self.export_json = gui.add_button("Export JSON", disabled=True)
            self.export_npz = gui.add_button("Export NPZ", disabled=True)
        self.export_json.on_click(lambda _: self.export("json"))
        self.export_npz.on_click(lambda _: self.export("npz"))
        self.show_segment.on_update(lambda _: self._draw_segment())
        self._segment: np.ndarray | None = None
        self._segment_node = None
        api, atomic = session.scene_api, session.target.atomic
        self.denoising = GripperNode(api, "/world/grasps/denoising", atomic=atomic)
        self.detected = GripperNode(api, "/world/grasps/detected", on_click=session.pick, atomic=atomic)
        self.compared = GripperNode(api, "/world/grasps/compare", atomic=atomic)
        self.first = GripperNode(api, "/world/grasps/first", atomic=atomic)  # the first round, until the result replaces it
        session.subscribe("scene", lambda _: self._cleared())
        session.subscribe("progress", self._progressed)
        session.subscribe("job", self._job_changed)
        session.subscribe("first", self._show_first)
        session.subscribe("result", self._show)
        session.subscribe("notice", self._notice)
        session.subscribe("pick", self._picked)
        session.subscribe("colours", self._recolour)

    def _cleared(self) -> None:
        for node in (self.denoising, self.first, self.detected, self.compared):
            node.remove()
        s = self.session
        self.readout.content = "" if s.detector else f"**No model loaded:** {s.detector_error}"
        self.grasp_info.content = self.grasp_list.content = ""
        self.export_json.disabled = self.export_npz.disabled = True
        self._segment = None
        self.show_segment.disabled = True
        self._draw_segment()

    def _notice(self, text: str) -> None:
        self.readout.content = text

    def _progressed(self, p: Progress) -> None:
        if self.detected.shown:
            self.detected.remove()  # the old result gives way to the new one landing
        self.denoising.show(p.poses, p.widths, glyphs.colours(["denoising"] * len(p.widths)))

    def _job_changed(self, running: bool) -> None:
        if not running:
            self.denoising.remove()
            self.first.remove()

    def _show_first(self, early: Result) -> None:
        """The first round's grippers, checked and coloured, while the rest of the candidates are drawn."""
        self.denoising.remove()
        if self.detected.shown:
            self.detected.remove()
        det = early.detection
        self.first.show(det.poses, det.widths, early.colours())
        self.readout.content = readouts.first_look(early)

    def _show(self, result: Result) -> None:
        self.denoising.remove()
        self.first.remove()
        det = result.detection
        self.detected.show(det.poses, det.widths, result.colours())
        if result.compare is not None:
            c = result.compare
            self.compared.show(c.poses, c.widths, glyphs.colours(["compare"] * len(c.widths)))
        elif self.compared.shown:
            self.compared.remove()
        self.readout.content = readouts.summary(result)
        self.grasp_list.content = readouts.best_first_table(result)
        self.grasp_info.content = CLICK_HINT
        self.export_json.disabled = self.export_npz.disabled = False
        self._segment = result.shown_object
        self.show_segment.disabled = self._segment is None
        self._draw_segment()

    def _draw_segment(self) -> None:
        scene = self.session.scene
        keep = None
        if self.show_segment.value and self._segment is not None and scene is not None and len(self._segment) == len(scene.points):
            keep = self._segment > 0.5
        if keep is None or not keep.any():
            if self._segment_node is not None:
                self._segment_node.remove()
                self._segment_node = None
            return
        xyz = scene.points[keep, :3]
        xyz = xyz * (1.0 - NUDGE / np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), NUDGE * 2))
        self._segment_node = self.session.scene_api.add_point_cloud(
            SEGMENT_NODE, xyz.astype(np.float32), np.broadcast_to(SEGMENT_RGB, (int(keep.sum()), 3)).copy(),
            point_size=SEGMENT_POINT_SIZE, point_shape="rounded", precision="float32")

    def _picked(self, index: int) -> None:
        r = self.session.result
        if r is not None:
            self.grasp_info.content = readouts.grasp_details(r, index)

    def _recolour(self, colours: np.ndarray | None) -> None:
        r = self.session.result
        if r is not None:
            self.detected.recolour(r.colours() if colours is None else colours)

    def export(self, fmt: str) -> tuple[str, bytes] | None:
        """Send the ranked list to the browser as a download; ``(name, bytes)``, or None with the reason shown."""
        scene = self.session.scene
        try:
            name, data = export_bytes(self.session.result, scene.id if scene is not None else None, fmt)
        except LGrasp6DError as exc:
            self.grasp_info.content = f"**Export failed:** {exc}"
            return None
        self.session.download(name, data)
        return name, data
