"""Procedural household objects: categories people name, real-world sizes, colours people name.

Every builder returns a watertight trimesh in the object's resting pose: base on the plane
z = 0, centred on the z axis, long objects already lying down. ``size`` in [0, 1] places the
object within its category's real size range (0 the smallest), so a scene can ask for a
clearly "small" and a clearly "large" one; the remaining proportions are drawn from ``rng``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import trimesh

COLOURS: dict[str, tuple[float, float, float]] = {
    "red": (0.80, 0.10, 0.10),
    "green": (0.15, 0.60, 0.20),
    "blue": (0.12, 0.30, 0.85),
    "yellow": (0.95, 0.85, 0.15),
    "orange": (0.95, 0.50, 0.08),
    "purple": (0.50, 0.20, 0.65),
    "pink": (0.95, 0.50, 0.70),
    "white": (0.93, 0.93, 0.90),
    "black": (0.10, 0.10, 0.10),
    "brown": (0.50, 0.30, 0.14),
    "grey": (0.55, 0.55, 0.57),
}

_ANY = tuple(COLOURS)


@dataclass(frozen=True)
class SceneObject:
    """One object: its category name, colour name and rgb, size fraction, and mesh in the resting pose."""

    category: str
    colour: str
    rgb: tuple[float, float, float]
    size: float
    mesh: trimesh.Trimesh


def _lerp(lo: float, hi: float, u: float) -> float:
    return lo + (hi - lo) * u


def _jitter(rng: np.random.Generator, u: float, spread: float = 0.15) -> float:
    """A secondary proportion near ``u``, so shapes vary without undoing the size order."""
    return float(np.clip(u + rng.uniform(-spread, spread), 0.0, 1.0))


def _revolve(profile: list[tuple[float, float]], sections: int = 32) -> trimesh.Trimesh:
    """Solid of revolution of an (r, z) profile that starts and ends on the axis."""
    mesh = trimesh.creation.revolve(np.asarray(profile, float), sections=sections)
    mesh.fix_normals()
    return mesh


def _tube(centres: np.ndarray, radii: np.ndarray, sections: int = 16) -> trimesh.Trimesh:
    """A closed tube along a polyline with a radius per vertex (ends capped with fans)."""
    n = len(centres)
    tangents = np.gradient(centres, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0])
    verts, faces = [], []
    angles = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    for c, t, r in zip(centres, tangents, radii):
        u = np.cross(t, ref)
        u /= np.linalg.norm(u)
        v = np.cross(t, u)
        verts.append(c + r * (np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v))
    verts = np.concatenate(verts + [centres[:1], centres[-1:]])
    start, end = n * sections, n * sections + 1
    for i in range(n - 1):
        for j in range(sections):
            a, b = i * sections + j, i * sections + (j + 1) % sections
            faces += [[a, b + sections, b], [a, a + sections, b + sections]]
    for j in range(sections):
        faces.append([start, (j + 1) % sections, j])
        last = (n - 1) * sections
        faces.append([end, last + j, last + (j + 1) % sections])
    mesh = trimesh.Trimesh(verts, np.asarray(faces), process=True)
    mesh.fix_normals()
    return mesh


def _rest(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Translate so the base is on z = 0 and the footprint is centred on the axis."""
    lo, hi = mesh.bounds
    mesh.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return mesh


def _union(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    return trimesh.boolean.union(meshes, engine="manifold")


# ----------------------------------------------------------------------------- builders


def mug(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    r, h, t = _lerp(0.034, 0.046, u), _lerp(0.08, 0.11, _jitter(rng, u)), 0.004
    body = _revolve([(0, 0), (r, 0), (r, h), (r - t, h), (r - t, 0.008), (0, 0.008)])
    major, minor = _lerp(0.022, 0.03, u), 0.006
    handle = trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=24, minor_sections=10)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([r + major * 0.35, 0, h * 0.52])
    cavity = trimesh.creation.cylinder(radius=r - t, height=h, sections=32)
    cavity.apply_translation([0, 0, 0.008 + h / 2 + 0.001])
    return trimesh.boolean.difference([_union([body, handle]), cavity], engine="manifold")


def bottle(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    r, h = _lerp(0.028, 0.042, u), _lerp(0.18, 0.27, _jitter(rng, u))
    neck = _lerp(0.012, 0.016, u)
    shoulder = h * rng.uniform(0.6, 0.7)
    return _revolve([(0, 0), (r, 0), (r, shoulder), (neck, shoulder + 0.045), (neck, h), (0, h)])


def can(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    r, h = _lerp(0.029, 0.034, u), _lerp(0.1, 0.125, _jitter(rng, u))
    return _revolve([(0, 0), (r - 0.003, 0), (r, 0.006), (r, h - 0.006), (r - 0.003, h), (0, h)])


def bowl(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    R, h, t = _lerp(0.06, 0.085, u), _lerp(0.045, 0.065, _jitter(rng, u)), 0.004
    rb = R * rng.uniform(0.45, 0.55)
    return _revolve([(0, 0), (rb, 0), (R, h), (R - t, h), (rb - t, t + 0.002), (0, t + 0.002)], sections=40)


def cup(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    top, h, t = _lerp(0.036, 0.045, u), _lerp(0.085, 0.12, _jitter(rng, u)), 0.003
    bottom = top * rng.uniform(0.68, 0.78)
    return _revolve([(0, 0), (bottom, 0), (top, h), (top - t, h), (bottom - t, 0.006), (0, 0.006)])


def plate(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    R, h = _lerp(0.075, 0.095, u), _lerp(0.016, 0.024, _jitter(rng, u))
    # a steep rim (about 55 degrees) a parallel jaw can pinch from above
    return _revolve([(0, 0), (R * 0.84, 0), (R, h), (R - 0.006, h), (R * 0.84 - 0.005, 0.006), (0, 0.006)], sections=48)


def _box(extents: tuple[float, float, float]) -> trimesh.Trimesh:
    return _rest(trimesh.creation.box(extents=extents))


def box(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    return _box((_lerp(0.08, 0.16, u), _lerp(0.06, 0.11, _jitter(rng, u)), _lerp(0.04, 0.1, _jitter(rng, u))))


def book(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    return _box((_lerp(0.15, 0.24, u), _lerp(0.11, 0.17, _jitter(rng, u)), _lerp(0.015, 0.04, _jitter(rng, u))))


def block(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    s = _lerp(0.03, 0.06, u)
    return _box((s, s * rng.uniform(0.9, 1.1), s * rng.uniform(0.9, 1.1)))


def ball(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    return _rest(trimesh.creation.icosphere(subdivisions=3, radius=_lerp(0.03, 0.06, u)))


def apple(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    r = _lerp(0.034, 0.045, u)
    body = trimesh.creation.icosphere(subdivisions=3, radius=r)
    body.apply_scale([1.0, 1.0, rng.uniform(0.85, 0.95)])
    stem = trimesh.creation.cylinder(radius=0.0025, height=0.02, sections=8)
    stem.apply_translation([0, 0, body.bounds[1, 2] + 0.006])
    return _rest(_union([body, stem]))


def banana(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    length, r = _lerp(0.15, 0.2, u), _lerp(0.015, 0.019, _jitter(rng, u))
    bend = rng.uniform(0.9, 1.3)  # radians of arc
    radius = length / bend
    s = np.linspace(-bend / 2, bend / 2, 18)
    centres = np.stack([radius * np.sin(s), radius * (1 - np.cos(s)), np.zeros_like(s)], 1)
    taper = np.sin(np.linspace(0.12, np.pi - 0.12, len(s))) ** 0.5
    return _rest(_tube(centres, r * taper))


def marker(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    length, r = _lerp(0.12, 0.15, u), _lerp(0.007, 0.01, _jitter(rng, u))
    mesh = _revolve([(0, 0), (r, 0), (r, length - 0.015), (r * 0.5, length - 0.003), (0, length)], sections=16)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    return _rest(mesh)


def hammer(u: float, rng: np.random.Generator) -> trimesh.Trimesh:
    length, r = _lerp(0.22, 0.3, u), _lerp(0.011, 0.014, _jitter(rng, u))
    handle = trimesh.creation.cylinder(radius=r, height=length, sections=16)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    head_len = _lerp(0.09, 0.11, u)
    head = trimesh.creation.box(extents=(0.026, head_len, 0.026))
    head.apply_translation([length / 2 - 0.013, 0, 0.013 - r])
    return _rest(_union([handle, head]))


@dataclass(frozen=True)
class Category:
    """A kind of object: its builder, the colours it comes in, and the noun prompts use."""

    name: str
    build: Callable[[float, np.random.Generator], trimesh.Trimesh]
    colours: tuple[str, ...] = _ANY


CATEGORIES: dict[str, Category] = {
    c.name: c
    for c in (
        Category("mug", mug),
        Category("bottle", bottle),
        Category("can", can, ("red", "green", "blue", "yellow", "orange", "white", "black", "grey", "purple")),
        Category("bowl", bowl),
        Category("cup", cup),
        Category("plate", plate, ("white", "blue", "green", "red", "yellow", "grey", "black", "pink")),
        Category("box", box),
        Category("book", book),
        Category("block", block),
        Category("ball", ball),
        Category("apple", apple, ("red", "green", "yellow")),
        Category("banana", banana, ("yellow", "green", "brown")),
        Category("marker", marker),
        Category("hammer", hammer, ("red", "black", "brown", "grey", "orange", "yellow", "blue")),
    )
}


def make_object(category: str, rng: np.random.Generator, colour: str | None = None, size: float | None = None) -> SceneObject:
    """Build one object of ``category``; colour and size fraction are drawn when not given."""
    cat = CATEGORIES[category]
    colour = colour if colour is not None else str(rng.choice(cat.colours))
    size = float(rng.uniform(0.0, 1.0)) if size is None else float(size)
    mesh = cat.build(size, rng)
    if not mesh.is_watertight:
        raise RuntimeError(f"{category} mesh is not watertight")
    return SceneObject(category, colour, COLOURS[colour], size, mesh)
