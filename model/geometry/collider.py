"""A scene's points as a python-fcl broad-phase tree, and the gripper marker as fcl cylinders against it.

The exact collision test of the lifting filters (``collision``) and of the IK preview (an arm's links against the
scene): each point a tiny sphere, the tree built once per scene. The vectorised prism test of
:func:`model.geometry.gripper.points_in_gripper` (``rule="union"``) is the cross-check.
"""

from __future__ import annotations

import fcl
import numpy as np

from model.geometry.gripper import FINGER_TIP, HALF_SPAN, RADIUS, REFERENCE_WIDTH, STEM_TOP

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
