"""The paper's post-processing filters for lifted grasps, each drop with its reason.

* ``collision``: the gripper (python-fcl: four cylinders of radius 5 mm — palm stem, cross bar
  and two fingers at the grasp's width, the marker of DESIGN.md) touches a scene point. The scene
  is a broad-phase tree of tiny spheres, one per point, built once per scene. The foundation's
  vectorised test (:func:`model.geometry.gripper.points_in_gripper`, ``rule="union"``, hexagonal prisms
  inscribed in these cylinders) is the cross-check; the two agree except for points in the
  0.7 mm between a prism face and its cylinder.
* ``misses_object``: the closing volume between the fingers holds no point of the object's 3D mask.

Grasps already dropped while lifting (``too_wide``, ``no_depth``) keep their reason.
"""

from __future__ import annotations

import fcl
import numpy as np

from annotate.lift.lift import LiftedObject, LiftedScene
from model.geometry.gripper import FINGER_TIP, HALF_SPAN, RADIUS, REFERENCE_WIDTH, STEM_TOP, points_in_closing_volume

POINT_RADIUS = 1e-4  # m: a scene point as a sphere; any positive size below the data's precision


class SceneCollider:
    """python-fcl collision of gripper markers against one scene's points."""

    def __init__(self, points: np.ndarray) -> None:
        xyz = np.asarray(points, float)[:, :3]
        self._sphere = fcl.Sphere(POINT_RADIUS)
        self._objects = [fcl.CollisionObject(self._sphere, fcl.Transform(p)) for p in xyz]
        self.manager = fcl.DynamicAABBTreeCollisionManager()
        self.manager.registerObjects(self._objects)
        self.manager.setup()

    @staticmethod
    def _parts(pose: np.ndarray, width: float) -> list[fcl.CollisionObject]:
        """The four cylinders in the scene frame (fcl cylinders run along their local z)."""
        x = HALF_SPAN * width / REFERENCE_WIDTH
        finger = FINGER_TIP - STEM_TOP
        R, t = pose[:3, :3], pose[:3, 3]
        along_x = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # local z -> grasp x
        parts = [
            (fcl.Cylinder(RADIUS, STEM_TOP), np.eye(3), np.array([0.0, 0.0, STEM_TOP / 2])),
            (fcl.Cylinder(RADIUS, 2 * x), along_x, np.array([0.0, 0.0, STEM_TOP])),
            (fcl.Cylinder(RADIUS, finger), np.eye(3), np.array([-x, 0.0, STEM_TOP + finger / 2])),
            (fcl.Cylinder(RADIUS, finger), np.eye(3), np.array([x, 0.0, STEM_TOP + finger / 2])),
        ]
        return [fcl.CollisionObject(g, fcl.Transform(R @ r, R @ c + t)) for g, r, c in parts if g.lz > 0]

    def collides(self, poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """``(M,)`` bool: the gripper at each pose and width touches a scene point."""
        out = np.zeros(len(widths), dtype=bool)
        for k, (pose, width) in enumerate(zip(np.asarray(poses, float), np.asarray(widths, float))):
            for part in self._parts(pose, float(width)):
                data = fcl.CollisionData(request=fcl.CollisionRequest(num_max_contacts=1))
                self.manager.collide(part, data, fcl.defaultCollisionCallback)
                if data.result.is_collision:
                    out[k] = True
                    break
        return out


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
