"""A URDF's structure checked in Python before Pinocchio reads it, and the mesh files it points to.

Pinocchio's C++ parser (urdfdom) reports problems as several lines on the process's stderr and then
one useless exception ("does not contain a valid URDF model"), and accepts some files it should not
(lower limit above upper, a zero joint axis). :func:`check_urdf` reads the file with expat (for
the line number of every element), refuses hostile XML (any ``<!DOCTYPE>``, so no entity can be
declared: no billion laughs, no external entities) and files over :data:`MAX_BYTES`, and checks
what the reachability preview relies on: ``<robot name>``; unique link and joint names; a known
type, a parent and a child link that exist for every joint; ``<limit lower upper effort velocity>``
on revolute/prismatic joints; one tree of links, no chain in it deeper than :data:`MAX_DEPTH`
joints (a longer one crashes Pinocchio); finite numbers within ±:data:`MAX_ABS` in ``origin``,
``axis`` and ``limit`` (effort and velocity: finite, not negative), a joint axis of non-zero length.
Each problem is one :class:`~model.errors.InputError` line naming the file, the line and the
element, e.g. ``arm.urdf line 42: <joint name="j3">: child link "l9" is not defined``.

:func:`missing_meshes` says which ``<mesh filename>`` of the visuals and collisions are not on
disk: relative names are resolved against the URDF's folder, ``package://pkg/rest`` against the
first folder named ``pkg`` found in the URDF's folder or its parents (itself, or a child of one of
them), ``file://`` names as paths; other URLs count as missing.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

from model.errors import InputError

MAX_BYTES = 16 * 1024 * 1024
MAX_LINKS = 10_000  # far above any real robot; bounds the time urdfdom and Pinocchio take
# Pinocchio's URDF reader recurses once per joint from the root (about 2 KiB of C stack each): a chain
# of ~4,000 joints overflows the main thread's 8 MiB stack and kills the process with SIGSEGV, 250
# overflow a 512 KiB thread stack (measured). Real arms and hands are under 50 joints deep; 200 load
# in a 512 KiB thread.
MAX_DEPTH = 200
# Lengths, angles and joint limits beyond a million metres or radians are typos or "unlimited" stand-ins;
# near 1e308 the forward kinematics overflow to inf. Effort and velocity are not bounded (unused here).
MAX_ABS = 1e6
MIN_AXIS = 1e-9  # a shorter axis leaves Pinocchio's normalisation unable to make it a unit vector
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
LIMITED = ("revolute", "prismatic")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def printable(text: str, limit: int = 60) -> str:
    """``text`` safe inside a one-line message: control characters escaped, long text cut."""
    shown = text if text.isprintable() else text.encode("unicode_escape").decode("ascii")
    return shown if len(shown) <= limit else shown[:limit] + "..."


def _q(text: str) -> str:
    return f'"{printable(text)}"'


@dataclass
class Element:
    """One XML element with the line it starts on (what ElementTree does not keep)."""

    tag: str
    attrib: dict[str, str]
    line: int
    children: list[Element] = field(default_factory=list)

    def find(self, tag: str) -> Element | None:
        return next((c for c in self.children if c.tag == tag), None)

    def iter(self, tag: str):
        """Every descendant (and self) with ``tag``, in document order (no recursion: nesting may be deep)."""
        todo = [self]
        while todo:
            element = todo.pop()
            if element.tag == tag:
                yield element
            todo.extend(reversed(element.children))

    def label(self) -> str:
        name = self.attrib.get("name")
        return f"<{printable(self.tag)}>" if name is None else f"<{printable(self.tag)} name={_q(name)}>"


@dataclass(frozen=True)
class UrdfSummary:
    """What the checks found: the robot's name, its links (root first) and the mesh filenames as written."""

    name: str
    links: tuple[str, ...]
    meshes: tuple[str, ...]


class _Refused(Exception):
    """Raised inside an expat handler: a declaration we do not accept, at expat's current line."""


def parse_xml(data: bytes, name: str) -> Element:
    """``data`` as an element tree with line numbers; one-line InputError for bad or hostile XML."""
    root: list[Element] = []
    stack: list[Element] = []
    parser = expat.ParserCreate()

    def start(tag: str, attrib: dict[str, str]) -> None:
        element = Element(tag, attrib, parser.CurrentLineNumber)
        (stack[-1].children if stack else root).append(element)
        stack.append(element)

    def refuse(*_args) -> None:
        raise _Refused("a <!DOCTYPE> or <!ENTITY> declaration; URDF files need none and they are refused "
                       "(entities can expand without bound or read other files)")

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda _tag: stack.pop()
    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    try:
        parser.Parse(data, True)
    except _Refused as exc:
        raise InputError(f"{name} line {parser.CurrentLineNumber}: {exc}") from None
    except expat.ExpatError as exc:
        reason = expat.ErrorString(exc.code)
        raise InputError(f"{name} line {exc.lineno}: not well-formed XML ({reason}, column {exc.offset + 1})") from None
    except (ValueError, RecursionError) as exc:  # e.g. an encoding expat does not know
        raise InputError(f"{name}: not readable XML ({exc})") from None
    return root[0]


def _where(name: str, element: Element, owner: Element | None = None) -> str:
    what = element.label() if owner is None or owner is element else f"{element.label()} of {owner.label()}"
    return f"{name} line {element.line}: {what}"


def _floats(name: str, element: Element, owner: Element, attr: str, count: int | None = None,
            bound: float | None = MAX_ABS) -> list[float] | None:
    """The finite numbers (within ``±bound``) in ``element``'s attribute ``attr`` (``count`` of them; None: one), or None if absent."""
    text = element.attrib.get(attr)
    if text is None:
        return None
    parts = text.split(" ") if count else [text.strip(" \t\r\n")]
    parts = [p for p in parts if p] if count else parts
    if count and len(parts) != count:
        raise InputError(f'{_where(name, element, owner)}: {attr}={_q(text)} needs {count} numbers, found {len(parts)}')
    values = []
    for part in parts:
        if not _NUMBER.fullmatch(part) or not math.isfinite(value := float(part)):
            what = f"{count} finite numbers" if count else "a finite number"
            hint = " (a xacro file? expand it with xacro first)" if "${" in text or "$(" in text else ""
            raise InputError(f"{_where(name, element, owner)}: {attr}={_q(text)} is not {what}{hint}")
        if bound is not None and abs(value) > bound:
            raise InputError(f"{_where(name, element, owner)}: {attr}={_q(text)} is beyond ±{bound:g} (metres or radians)")
        values.append(value)
    return values


def _check_origins(name: str, owner: Element) -> None:
    for origin in owner.iter("origin"):
        _floats(name, origin, owner, "xyz", 3)
        _floats(name, origin, owner, "rpy", 3)


def _check_joint(name: str, joint: Element, links: dict[str, Element]) -> tuple[str, str]:
    """A joint's own checks; its (parent, child) link names."""
    kind = joint.attrib.get("type")
    if kind not in JOINT_TYPES:
        what = "has no type" if kind is None else f"has type {_q(kind)}"
        raise InputError(f"{_where(name, joint)}: {what} (known: {', '.join(JOINT_TYPES)})")
    ends = []
    for end in ("parent", "child"):
        element = joint.find(end)
        link = None if element is None else element.attrib.get("link")
        if link is None:
            raise InputError(f'{_where(name, joint)}: no <{end} link="..."/>')
        if link not in links:
            raise InputError(f"{name} line {element.line}: {joint.label()}: {end} link {_q(link)} is not defined")
        ends.append(link)
    if ends[0] == ends[1]:
        raise InputError(f"{_where(name, joint)}: parent and child are the same link {_q(ends[0])}")
    _check_origins(name, joint)
    axis = joint.find("axis")
    if axis is not None:
        xyz = _floats(name, axis, joint, "xyz", 3)
        if xyz is not None and math.hypot(*xyz) < MIN_AXIS:
            raise InputError(f"{_where(name, axis, joint)}: the axis xyz={_q(axis.attrib['xyz'])} has (next to) zero length")
    limit = joint.find("limit")
    if kind in LIMITED and limit is None:
        raise InputError(f'{_where(name, joint)}: a {kind} joint needs <limit lower="..." upper="..." effort="..." velocity="..."/>')
    if limit is not None:
        values = {attr: _floats(name, limit, joint, attr, bound=None if attr in ("effort", "velocity") else MAX_ABS)
                  for attr in ("lower", "upper", "effort", "velocity")}
        absent = [attr for attr in ("lower", "upper") if values[attr] is None] if kind in LIMITED else []
        absent += [attr for attr in ("effort", "velocity") if values[attr] is None]
        if absent:
            raise InputError(f"{_where(name, limit, joint)}: no {' and no '.join(absent)}")
        if kind in LIMITED and values["lower"][0] > values["upper"][0]:
            raise InputError(f"{_where(name, limit, joint)}: lower={_q(limit.attrib['lower'])} is above upper={_q(limit.attrib['upper'])}")
        for attr in ("effort", "velocity"):
            if values[attr][0] < 0:
                raise InputError(f"{_where(name, limit, joint)}: {attr}={_q(limit.attrib[attr])} is negative")
    return ends[0], ends[1]


def _unique(name: str, elements: list[Element], kind: str) -> dict[str, Element]:
    seen: dict[str, Element] = {}
    for element in elements:
        if "name" not in element.attrib or not element.attrib["name"]:
            raise InputError(f"{_where(name, element)}: a {kind} without a name")
        if any(c.isspace() or not c.isprintable() for c in element.attrib["name"]):
            # expat turns a raw newline or tab in an attribute into a space, Pinocchio's XML parser does not:
            # the two would read different names
            raise InputError(f"{_where(name, element)}: a {kind} name with spaces or control characters; "
                             "use letters, digits and _ - / .")
        first = seen.setdefault(element.attrib["name"], element)
        if first is not element:
            raise InputError(f"{_where(name, element)}: a second {kind} of that name (the first is on line {first.line})")
    return seen


def _tree(name: str, links: dict[str, Element], edges: list[tuple[Element, str, str]]) -> tuple[str, ...]:
    """The link names root first; InputError unless the joints join the links into one tree."""
    parent_of: dict[str, tuple[Element, str]] = {}  # child link -> (its joint, the parent link)
    children: dict[str, list[str]] = {}
    for joint, parent, child in edges:
        if child in parent_of:
            first = parent_of[child][0]
            raise InputError(f"{_where(name, joint)}: link {_q(child)} already has a parent (joint {_q(first.attrib['name'])} "
                             f"on line {first.line}); a link has one parent")
        parent_of[child] = (joint, parent)
        children.setdefault(parent, []).append(child)
    roots = [link for link in links if link not in parent_of]
    if not roots:
        seen, link = set(), next(iter(links))
        while link not in seen:  # walk up the parents until one repeats: that link is on a cycle
            seen.add(link)
            link = parent_of[link][1]
        raise InputError(f"{_where(name, parent_of[link][0])}: the joints form a cycle through link {_q(link)}: "
                         "every link is some joint's child, so there is no root link")
    if len(roots) > 1:
        raise InputError(f"{_where(name, links[roots[1]])}: a second root link (the first is {_q(roots[0])}): "
                         "no joint has it as child, so the links do not form one tree")
    order, todo = [], [(roots[0], 0)]
    while todo:
        link, depth = todo.pop()
        if depth > MAX_DEPTH:
            raise InputError(f"{_where(name, parent_of[link][0])}: link {_q(link)} is {depth} joints from the root; "
                             f"chains over {MAX_DEPTH} joints are refused (Pinocchio's parser would overflow its stack)")
        order.append(link)
        todo.extend((child, depth + 1) for child in reversed(children.get(link, [])))
    if len(order) < len(links):
        reached = set(order)
        stray = next(link for link in links if link not in reached)
        raise InputError(f"{_where(name, parent_of[stray][0])}: link {_q(stray)} is not in the tree under the root link "
                         f"{_q(roots[0])}: its chain of parent links goes round a cycle")
    return tuple(order)


def check_urdf_bytes(data: bytes, name: str) -> UrdfSummary:
    """Check the URDF text ``data`` (called ``name`` in messages); what it holds, or one-line InputError."""
    if len(data) > MAX_BYTES:
        raise InputError(f"{name} is {len(data) / 2**20:.1f} MiB; robot descriptions over {MAX_BYTES // 2**20} MiB are refused")
    robot = parse_xml(data, name)
    if robot.tag != "robot":
        raise InputError(f"{_where(name, robot)}: the root element must be <robot name=\"...\">")
    if not robot.attrib.get("name"):
        raise InputError(f"{_where(name, robot)}: <robot> needs a name")
    link_elements = [c for c in robot.children if c.tag == "link"]
    joint_elements = [c for c in robot.children if c.tag == "joint"]
    if not link_elements:
        raise InputError(f"{_where(name, robot)}: no <link> elements")
    if len(link_elements) > MAX_LINKS:
        raise InputError(f"{_where(name, robot)}: {len(link_elements)} links; more than {MAX_LINKS} are refused")
    links = _unique(name, link_elements, "link")
    _unique(name, joint_elements, "joint")
    for link in link_elements:
        _check_origins(name, link)
    edges = [(joint, *_check_joint(name, joint, links)) for joint in joint_elements]
    order = _tree(name, links, edges)
    meshes = tuple(
        mesh.attrib["filename"]
        for link in link_elements for part in link.children if part.tag in ("visual", "collision")
        for mesh in part.iter("mesh") if mesh.attrib.get("filename")
    )
    return UrdfSummary(robot.attrib["name"], order, meshes)


def check_urdf(path: str | os.PathLike) -> UrdfSummary:
    """Read and check the URDF file ``path`` (size first, so a huge file is not read)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise InputError(f"{path} is {size / 2**20:.1f} MiB; robot descriptions over {MAX_BYTES // 2**20} MiB are refused")
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    return check_urdf_bytes(data, str(path))


def resolve_mesh(filename: str, urdf: Path) -> Path | None:
    """Where ``filename`` (as written in ``urdf``) lies on disk, or None when it cannot be resolved."""
    folder = urdf.resolve().parent
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://"):].partition("/")
        for base in (folder, *folder.parents):
            if base.name == package:
                return base / rest
            if (base / package).is_dir():
                return base / package / rest
        return None
    if filename.startswith("file://"):
        return Path(filename[len("file://"):])
    if "://" in filename:
        return None
    return folder / filename


def missing_meshes(meshes: tuple[str, ...], urdf: Path) -> tuple[str, ...]:
    """The mesh filenames (as written, each once) that are not files on disk."""
    missing = []
    for filename in dict.fromkeys(meshes):
        try:
            path = resolve_mesh(filename, urdf)
            found = path is not None and path.is_file()
        except (OSError, ValueError):  # a name the OS cannot even look up (NUL byte, too long)
            found = False
        if not found:
            missing.append(filename)
    return tuple(missing)
