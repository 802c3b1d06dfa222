"""Ray-cast a tabletop (open3d ``RaycastingScene``, CPU) into points, masks, an RGB image and depth.

The point cloud is what a depth camera sampled uniformly over its image sees: ``N_POINTS``
rays through uniformly random (continuous) pixel positions, back-projected hits in the camera
frame, coloured by the hit surface's colour with mild Lambert shading so geometry reads in the
colours. Each ray's hit geometry gives the per-object masks, so masks are exact and disjoint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
import trimesh

from annotate.lift.lift_convention import IMAGE_SIZE
from annotate.synth.scene_layout import FLOOR_RGB, Layout, floor_mesh, table_mesh

N_POINTS = 8192
TABLE_LABEL = -1
FLOOR_LABEL = -2
_LIGHT_WORLD = np.array([0.35, -0.25, -1.0]) / np.linalg.norm([0.35, -0.25, -1.0])  # direction light travels


@dataclass
class SceneGeometry:
    """The scene in the camera frame: object meshes, table and floor, their colours, the camera matrix."""

    meshes: list[trimesh.Trimesh]
    rgbs: list[tuple[float, float, float]]
    table: trimesh.Trimesh
    table_rgb: tuple[float, float, float]
    floor: trimesh.Trimesh
    K: np.ndarray
    camera_pose: np.ndarray  # camera -> world, for world-anchored texture and light

    @classmethod
    def from_layout(cls, layout: Layout) -> "SceneGeometry":
        w2c = layout.world_to_camera
        meshes = [p.world_mesh().apply_transform(w2c) for p in layout.objects]
        return cls(
            meshes=meshes,
            rgbs=[p.obj.rgb for p in layout.objects],
            table=table_mesh().apply_transform(w2c),
            table_rgb=layout.table_rgb,
            floor=floor_mesh().apply_transform(w2c),
            K=layout.K,
            camera_pose=layout.camera_pose,
        )

    def table_plane(self) -> tuple[np.ndarray, float]:
        """The table top ``n . p = d`` in the camera frame, ``n`` pointing up (towards the objects)."""
        n = self.camera_pose[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        origin = np.linalg.inv(self.camera_pose) @ np.array([0.0, 0.0, 0.0, 1.0])
        return n, float(n @ origin[:3])


@dataclass
class Rendering:
    """Rays cast through given pixel positions: hit points, colours, labels (object index, or table/floor)."""

    points: np.ndarray  # (N, 6) float64 xyz + rgb
    labels: np.ndarray  # (N,) int: object index, TABLE_LABEL or FLOOR_LABEL


class Renderer:
    """One ``RaycastingScene`` of a scene, reused for the point cloud, the image and the depth map."""

    def __init__(self, geometry: SceneGeometry, threads: int = 1) -> None:
        self.geometry = geometry
        self.threads = threads
        self.scene = o3d.t.geometry.RaycastingScene()
        self._label: dict[int, int] = {}
        self._rgb: dict[int, np.ndarray] = {}
        parts = [(m, i, rgb) for i, (m, rgb) in enumerate(zip(geometry.meshes, geometry.rgbs))]
        parts += [(geometry.table, TABLE_LABEL, geometry.table_rgb), (geometry.floor, FLOOR_LABEL, FLOOR_RGB)]
        for mesh, label, rgb in parts:
            gid = self.scene.add_triangles(
                o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)), o3d.core.Tensor(np.asarray(mesh.faces, np.uint32))
            )
            self._label[gid] = label
            self._rgb[gid] = np.asarray(rgb, float)
        size = max(self._label) + 1
        self._label_lut = np.zeros(size, np.int64)
        self._rgb_lut = np.zeros((size, 3))
        for gid, label in self._label.items():
            self._label_lut[gid], self._rgb_lut[gid] = label, self._rgb[gid]
        self._light = geometry.camera_pose[:3, :3].T @ _LIGHT_WORLD

    def cast(self, u: np.ndarray, v: np.ndarray) -> Rendering:
        """Cast rays through pixel positions ``(u, v)`` (continuous, pixel centre at +0.5)."""
        K = self.geometry.K
        dirs = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
        rays = np.concatenate([np.zeros_like(dirs), dirs], 1).astype(np.float32)
        hit = self.scene.cast_rays(o3d.core.Tensor(rays), nthreads=self.threads)
        t = hit["t_hit"].numpy().astype(np.float64)
        gids = hit["geometry_ids"].numpy().astype(np.int64)
        normals = hit["primitive_normals"].numpy().astype(np.float64)
        if not np.isfinite(t).all():
            raise RuntimeError("a camera ray missed the scene (the floor should catch every ray)")
        xyz = dirs * t[:, None]
        labels = self._label_lut[gids]
        base = self._rgb_lut[gids]
        rgb = base * self._shade(xyz, normals, dirs)[:, None] * self._texture(xyz, labels)[:, None]
        return Rendering(np.concatenate([xyz, np.clip(rgb, 0.0, 1.0)], 1), labels)

    def _shade(self, xyz: np.ndarray, normals: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Mild Lambert shading: ambient 0.6, diffuse 0.4, normals turned to face the camera."""
        facing = np.where((np.einsum("ij,ij->i", normals, dirs) > 0)[:, None], -normals, normals)
        return 0.6 + 0.4 * np.clip(-facing @ self._light, 0.0, 1.0)

    def _texture(self, xyz: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """A faint wood-like grain on the table, anchored in the world so it does not swim with the camera."""
        world = xyz @ self.geometry.camera_pose[:3, :3].T + self.geometry.camera_pose[:3, 3]
        grain = 1.0 + 0.04 * np.sin(60.0 * world[:, 0] + 3.0 * np.sin(7.0 * world[:, 1]))
        return np.where(labels == TABLE_LABEL, grain, 1.0)

    def point_cloud(self, rng: np.random.Generator, n: int = N_POINTS) -> Rendering:
        """``n`` points from rays through uniformly random pixel positions of the image."""
        u = rng.uniform(0.0, IMAGE_SIZE, n)
        v = rng.uniform(0.0, IMAGE_SIZE, n)
        return self.cast(u, v)

    def image(self, size: int = IMAGE_SIZE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB ``(H, W, 3)`` uint8, z-depth ``(H, W)`` float32 metres and labels ``(H, W)`` through pixel centres."""
        v, u = np.mgrid[0:size, 0:size].astype(np.float64) + 0.5
        r = self.cast(u.ravel(), v.ravel())
        rgb = np.round(r.points[:, 3:] * 255.0).astype(np.uint8).reshape(size, size, 3)
        depth = r.points[:, 2].astype(np.float32).reshape(size, size)
        return rgb, depth, r.labels.reshape(size, size)

    def first_hit(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Exact z-depth and label seen through each pixel position."""
        r = self.cast(np.asarray(u, float), np.asarray(v, float))
        return r.points[:, 2], r.labels
