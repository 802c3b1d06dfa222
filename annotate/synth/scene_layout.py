"""A tabletop scene: which objects, where they rest, and where the camera looks from.

World frame: the table top is the plane z = 0 (z up). Objects rest on it in their canonical
pose with a random yaw and never interpenetrate (python-fcl distance through trimesh's
collision manager, with a clearance). The camera sits 0.5-0.8 m from a point near the table
centre, 50-80 degrees above the table plane, and looks at it, like the public samples (points
at z ~ 0.4-1.3 m). Camera frame: x right, y down, z forward (DESIGN.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from annotate.lift.lift_convention import IMAGE_SIZE, intrinsics
from annotate.synth.objects import CATEGORIES, COLOURS, SceneObject, make_object

TABLE_COLOURS: dict[str, tuple[float, float, float]] = {
    "light wood": (0.76, 0.62, 0.45),
    "dark wood": (0.42, 0.30, 0.20),
    "light grey": (0.72, 0.72, 0.70),
    "slate": (0.33, 0.36, 0.40),
}
FLOOR_RGB = (0.45, 0.45, 0.47)
TABLE_TOP = (2.0, 1.6)  # m, extents of the table top, large enough to fill most of the view
TABLE_THICKNESS = 0.03
FLOOR_Z = -0.75
DISTRACTOR_PROB = 0.5  # share of scenes with a same-category pair (the issue asks for >= 1/3)
SIZE_APART = 0.55  # size fractions of a same-colour distractor pair differ by at least this


@dataclass
class PlacedObject:
    """An object and its pose on the table (world frame)."""

    obj: SceneObject
    pose: np.ndarray  # (4, 4) object -> world

    def world_mesh(self) -> trimesh.Trimesh:
        return self.obj.mesh.copy().apply_transform(self.pose)


@dataclass
class Layout:
    """The objects on the table, the table colour, and the camera (pose camera -> world, intrinsics)."""

    objects: list[PlacedObject]
    table_rgb: tuple[float, float, float]
    camera_pose: np.ndarray
    K: np.ndarray
    has_distractor: bool

    @property
    def world_to_camera(self) -> np.ndarray:
        return np.linalg.inv(self.camera_pose)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """Camera -> world pose with z towards ``target``, y down (against ``up``), x right."""
    f = target - eye
    f = f / np.linalg.norm(f)
    x = np.cross(f, up)
    x /= np.linalg.norm(x)
    y = np.cross(f, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, f, eye
    return pose


def sample_camera(rng: np.random.Generator) -> np.ndarray:
    """Camera -> world pose: 0.5-0.8 m away, 50-80 degrees elevation, any azimuth."""
    distance = rng.uniform(0.5, 0.8)
    elevation = np.radians(rng.uniform(50.0, 80.0))
    azimuth = rng.uniform(0.0, 2 * np.pi)
    target = np.array([*rng.uniform(-0.03, 0.03, 2), 0.0])
    eye = target + distance * np.array(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
    )
    return look_at(eye, target)


def choose_objects(rng: np.random.Generator) -> tuple[list[SceneObject], bool]:
    """2-6 objects; with probability ``DISTRACTOR_PROB`` two share a category (other colour or size)."""
    n = int(rng.choice([2, 3, 4, 5, 6], p=[0.2, 0.3, 0.25, 0.15, 0.1]))
    names = list(CATEGORIES)
    distractor = bool(rng.random() < DISTRACTOR_PROB)
    cats = [str(c) for c in rng.choice(names, size=n - 1 if distractor else n, replace=False)]
    objects = [make_object(c, rng) for c in cats]
    if distractor:
        twin = objects[0]
        cat = CATEGORIES[twin.category]
        if rng.random() < 0.65 and len(cat.colours) > 1:
            colour = str(rng.choice([c for c in cat.colours if c != twin.colour]))
            objects.insert(1, make_object(twin.category, rng, colour=colour))
        else:  # same colour, clearly different size: "the small red mug"
            small = twin.size < 0.5
            size = rng.uniform(min(1.0, twin.size + SIZE_APART), 1.0) if small else rng.uniform(0.0, max(0.0, twin.size - SIZE_APART))
            objects.insert(1, make_object(twin.category, rng, colour=twin.colour, size=float(size)))
    return objects, distractor


def in_view(points_world: np.ndarray, world_to_camera: np.ndarray, K: np.ndarray, margin: float) -> bool:
    p = points_world @ world_to_camera[:3, :3].T + world_to_camera[:3, 3]
    if (p[:, 2] <= 0.1).any():
        return False
    u = K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]
    v = K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]
    lo, hi = margin, IMAGE_SIZE - margin
    return bool(((u > lo) & (u < hi) & (v > lo) & (v < hi)).all())


def place_objects(
    objects: list[SceneObject], camera_pose: np.ndarray, K: np.ndarray, rng: np.random.Generator, tries: int = 60
) -> list[PlacedObject]:
    """Rest each object on the table at a random spot in view, at least a clearance from the others.

    Objects that find no free spot in ``tries`` attempts are left out (the caller keeps >= 2).
    """
    manager = trimesh.collision.CollisionManager()
    w2c = np.linalg.inv(camera_pose)
    # the table point the camera looks at: where its optical axis meets z = 0
    eye, fwd = camera_pose[:3, 3], camera_pose[:3, 2]
    centre = eye - fwd * (eye[2] / fwd[2])
    placed: list[PlacedObject] = []
    for k, obj in enumerate(objects):
        corners = trimesh.bounds.corners(obj.mesh.bounds)
        for _ in range(tries):
            yaw = rng.uniform(0, 2 * np.pi)
            xy = centre[:2] + rng.uniform(-0.2, 0.2, 2)
            pose = trimesh.transformations.rotation_matrix(yaw, [0, 0, 1])
            pose[:2, 3] = xy
            world_corners = corners @ pose[:3, :3].T + pose[:3, 3]
            if not in_view(world_corners, w2c, K, margin=12):
                continue
            clearance = rng.uniform(0.015, 0.05)
            if placed and manager.min_distance_single(obj.mesh, transform=pose) < clearance:
                continue
            manager.add_object(f"o{k}", obj.mesh, transform=pose)
            placed.append(PlacedObject(obj, pose))
            break
    return placed


def sample_layout(rng: np.random.Generator) -> Layout:
    """A full tabletop: camera, objects placed without interpenetration, table colour."""
    K = intrinsics()
    while True:
        camera_pose = sample_camera(rng)
        objects, distractor = choose_objects(rng)
        placed = place_objects(objects, camera_pose, K, rng)
        kept = {id(p.obj) for p in placed}
        # a distractor pair only counts when both members made it onto the table
        distractor = distractor and id(objects[0]) in kept and id(objects[1]) in kept
        if len(placed) >= 2:
            break
    table = str(rng.choice(list(TABLE_COLOURS)))
    return Layout(placed, TABLE_COLOURS[table], camera_pose, K, distractor)


def table_mesh() -> trimesh.Trimesh:
    """The table top as a box whose top face is z = 0."""
    top = trimesh.creation.box(extents=(*TABLE_TOP, TABLE_THICKNESS))
    top.apply_translation([0, 0, -TABLE_THICKNESS / 2])
    return top


def floor_mesh() -> trimesh.Trimesh:
    """A large floor far below the table, so every camera ray hits something."""
    floor = trimesh.creation.box(extents=(30.0, 30.0, 0.01))
    floor.apply_translation([0, 0, FLOOR_Z - 0.005])
    return floor


__all__ = ["COLOURS", "Layout", "PlacedObject", "sample_layout", "look_at", "table_mesh", "floor_mesh"]
