"""Fixtures of the viewer tests."""

from __future__ import annotations

import time

import numpy as np
import pytest
import viser.transforms as vtf


def _project_by_hand(points_world: np.ndarray, wxyz, position, fov: float, aspect: float):
    """Screen coordinates (0..1, y down) of world points through a browser camera as viser reports it, and which lie
    in front: into the camera's frame (x right, y down, z ahead), then the pinhole with its vertical field of view.
    Written here, apart from the product's own projection, so a test checks the product against it."""
    cam = (np.asarray(points_world, float) - np.asarray(position, float)) @ vtf.SO3(np.asarray(wxyz)).as_matrix()
    tan = np.tan(float(fov) / 2.0)
    u = 0.5 + 0.5 * cam[:, 0] / (cam[:, 2] * tan * float(aspect))
    v = 0.5 + 0.5 * cam[:, 1] / (cam[:, 2] * tan)
    return u, v, cam[:, 2] > 0


@pytest.fixture
def project_by_hand():
    """The hand pinhole projection the browser tests check selections and clicks against."""
    return _project_by_hand


def _send_until_seen(devtools, action, seen: list, what: str, tries: int = 3) -> None:
    """Do a browser ``action`` (a drag, a click) until ``seen`` fills: the client registers a callback a moment after
    the viewer asks for it, and an action sent before that is lost."""
    for _ in range(tries):
        time.sleep(1.0)
        action()
        try:
            devtools.wait_until(lambda: seen, 10, what)
            return
        except TimeoutError:
            continue


@pytest.fixture
def send_until_seen():
    """:func:`_send_until_seen`, for the browser tests of the Label and Target panels."""
    return _send_until_seen
