"""A set of grippers drawn as one instanced mesh node, redrawn in place while its size holds.

Every panel that draws grippers (ground truth, delivered, compared, lifted for review) uses one
of these, so the marker mesh, the batched-mesh options and the click wiring live in one place.
"""

from __future__ import annotations

from contextlib import nullcontext
from typing import Any, Callable, ContextManager

import numpy as np

from app.viewer import glyphs


class GripperNode:
    """Grippers under one scene-graph name; ``on_click(index)`` fires on a click when given."""

    def __init__(self, scene_api: Any, name: str, on_click: Callable[[int], None] | None = None,
                 atomic: Callable[[], ContextManager] | None = None) -> None:
        self.scene_api = scene_api
        self.name = name
        self.on_click = on_click
        self._atomic = atomic or nullcontext  # the client's ``atomic()``: an in-place update reaches the browser as one message
        self.handle: Any = None
        self._vertices, self._faces = glyphs.marker()

    def show(self, poses: np.ndarray, widths: np.ndarray, colours: np.ndarray) -> None:
        """Draw these grippers (updating the node in place when the count is unchanged and it is not clickable)."""
        wxyz, pos, scales = glyphs.instances(poses, widths)
        h = self.handle
        if h is not None and self.on_click is None and len(h.batched_positions) == len(pos):
            with self._atomic():
                h.batched_wxyzs, h.batched_positions, h.batched_scales, h.batched_colors = wxyz, pos, scales, colours
            return
        self.handle = self.scene_api.add_batched_meshes_simple(
            self.name, self._vertices, self._faces, batched_wxyzs=wxyz, batched_positions=pos, batched_scales=scales,
            batched_colors=colours, lod="off", cast_shadow=False, receive_shadow=False,
        )
        if self.on_click is not None:
            callback = self.on_click
            self.handle.on_click(lambda ev: callback(ev.instance_index))

    def recolour(self, colours: np.ndarray) -> bool:
        """New colours for the grippers shown; False when there are none or the count differs."""
        if self.handle is None or len(colours) != len(self.handle.batched_positions):
            return False
        self.handle.batched_colors = colours
        return True

    @property
    def shown(self) -> bool:
        """Whether the node is drawn."""
        return self.handle is not None

    def remove(self) -> None:
        """Take the grippers off the scene."""
        self.scene_api.remove_by_name(self.name)
        self.handle = None
