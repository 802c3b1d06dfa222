"""The paper's post-processing filters for lifted grasps, each drop with its reason.

* ``collision``: the gripper (python-fcl: four cylinders of radius 5 mm — palm stem, cross bar
  and two fingers at the grasp's width, the marker of DESIGN.md) touches a scene point. The scene
  is a broad-phase tree of tiny spheres, one per point, built once per scene. The foundation's
  vectorised test (:func:`model.geometry.gripper.points_in_gripper`, ``rule="union"``, hexagonal prisms
  inscribed in these cylinders) is the cross-check; the two agree except for points in the
  0.7 mm between a prism face and its cylinder. The collider itself lives in
  :mod:`model.geometry.collider` (the IK preview tests the arm's links against the scene with it too).
* ``misses_object``: the closing volume between the fingers holds no point of the object's 3D mask.

Grasps already dropped while lifting (``too_wide``, ``no_depth``) keep their reason.
"""

from __future__ import annotations

import numpy as np

from annotate.lift.lift import LiftedObject, LiftedScene
from model.geometry.collider import SceneCollider
from model.geometry.gripper import points_in_closing_volume

def apply_filters(points: np.ndarray, mask: np.ndarray | None, obj: LiftedObject, collider: SceneCollider) -> LiftedObject:
    """Give each still-passing grasp of ``obj`` its filter verdict: collision first, then misses_object."""
    reasons = list(obj.reasons)
    todo = np.array([r is None for r in reasons], dtype=bool)
    if todo.any():
        idx = np.nonzero(todo)[0]
        hit = collider.collides(obj.poses[idx], obj.widths[idx])
        if mask is not None and mask.any():
            inside = points_in_closing_volume(points[:, :3], obj.poses[idx], obj.widths[idx])
            on_object = inside[:, mask.astype(bool)].any(1)
        else:
            on_object = np.zeros(len(idx), dtype=bool)
        for k, i in enumerate(idx):
            reasons[i] = "collision" if hit[k] else None if on_object[k] else "misses_object"
    return LiftedObject(obj.poses, obj.widths, reasons, obj.rects)


def filter_scene(lifted: LiftedScene) -> LiftedScene:
    """Every object of a lifted scene through :func:`apply_filters`, against one collider of its points."""
    collider = SceneCollider(lifted.points)
    for i, obj in lifted.objects.items():
        lifted.objects[i] = apply_filters(lifted.points, lifted.masks.get(i), obj, collider)
    return lifted
