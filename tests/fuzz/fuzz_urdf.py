"""Coverage-guided fuzzing (atheris) of the URDF reader: :func:`app.ik.urdf_check.check_urdf_bytes` then :func:`app.ik.robot.load_robot`.

Every input is checked as ``x.urdf``: the checker must give a summary or a one-line
:class:`~model.errors.InputError` naming the file. An input it passes is written to a file and
loaded by ``load_robot`` (Pinocchio's C++ parser included) with its first link as the tool frame:
again a :class:`~app.ik.robot.Robot` whose joint origins and tool pose are finite at the nominal
configuration and at both joint limits, or a one-line InputError. Any other exception, a numpy
warning (turned into an error here), or a crash of the process (a segfault in Pinocchio: libFuzzer
reports the deadly signal and keeps the input) is a bug. Seeds are the shipped iiwa 14 and small
variants made in code.

Byte mutations mostly break the XML, and the C++ parser is not instrumented, so half the
mutations are structural (:func:`mutate`): an element removed, copied or moved, an attribute set
to an edge value (``nan``, ``1e308``, a wrong count of numbers, another element's name), a joint
type changed; the XML stays well formed and reaches Pinocchio. Run
(atheris is not a project dependency: ``pip install atheris``)::

    python tests/fuzz/fuzz_urdf.py -runs=20000 [corpus_dir] [libFuzzer flags]

Without a corpus folder (or files to replay) the seeds are written to a temporary one. Importing this
module only defines :func:`one_input`, :func:`mutate` and :func:`seeds`; atheris is imported and
the reader instrumented by :func:`harness.fuzz` when it runs as a script.
"""

from __future__ import annotations

import copy
import random
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from app.ik import robot as robot_module  # noqa: E402
from app.ik import urdf_check  # noqa: E402
from app.ik.robot import IIWA14_URDF, load_robot  # noqa: E402
from app.ik.urdf_check import JOINT_TYPES, check_urdf_bytes  # noqa: E402
from model.errors import InputError  # noqa: E402

NAME = "x.urdf"
VALUES = ("0", "-0", "1", "-1", "0.5", "3.14159", "1e6", "1e308", "-1e308", "1e-320", "nan", "inf", "", " ", "1 2",
          "0 0 0", "1 0 0", "0 0 1e-300", "1e308 1e308 1e308", "-1e308 0 1e308", "1 2 3 4", "0x10 0 0", "1,0,0")
ATTRIBUTES = ("name", "type", "link", "xyz", "rpy", "lower", "upper", "effort", "velocity", "joint", "multiplier",
              "offset", "filename", "scale", "size", "radius", "length", "value", "rgba")
TAGS = ("link", "joint", "parent", "child", "origin", "axis", "limit", "mimic", "visual", "collision", "geometry",
        "mesh", "box", "inertial", "mass", "dynamics", "material", "robot")


def _one_line(exc: InputError, prefix: str) -> None:
    text = str(exc)
    if "\n" in text or not text.startswith(prefix):
        raise AssertionError(f"not a one-line message naming {prefix}: {text!r}") from None


def one_input(data: bytes) -> None:
    """Check then load ``data``; raise AssertionError (or let the bug's own exception out) on anything but a clean result."""
    try:
        summary = check_urdf_bytes(data, NAME)
    except InputError as exc:
        _one_line(exc, f"{NAME} ")
        return
    with tempfile.TemporaryDirectory(prefix="fuzz-urdf-") as folder:  # Pinocchio reads a file; none is left behind
        path = Path(folder) / NAME
        path.write_bytes(data)
        try:
            robot = load_robot(path, summary.links[0])
        except InputError as exc:
            _one_line(exc, str(path))
            return
    for q in (robot.home, robot.lower, robot.upper):
        if not np.isfinite(q).all() or not np.isfinite(robot.fk(q)).all() or not np.isfinite(robot.bones(q)).all():
            raise AssertionError(f"the kinematics at q={q.tolist()} are not finite")
    if robot.notice is not None and "\n" in robot.notice:
        raise AssertionError(f"the notice runs over several lines: {robot.notice!r}")


def _structural(data: bytes, rng: random.Random) -> bytes | None:
    """One structural change of ``data`` as URDF (None when it is not XML ElementTree reads)."""
    try:
        root = ET.fromstring(data)
    except (ET.ParseError, ValueError):
        return None
    elements = list(root.iter())
    parent_of = {child: parent for parent in elements for child in parent}
    names = [v for e in elements for k, v in e.attrib.items() if k in ("name", "link", "joint")] or ["x"]
    target = rng.choice(elements)
    op = rng.randrange(7)
    if op == 0:  # an attribute to an edge value or another element's name
        attr = rng.choice(list(target.attrib) + list(ATTRIBUTES)) if rng.random() < 0.3 else rng.choice(list(target.attrib) or ["name"])
        target.set(attr, rng.choice(VALUES + tuple(names)))
    elif op == 1 and target in parent_of:
        parent_of[target].remove(target)
    elif op == 2 and target in parent_of:
        parent_of[target].insert(rng.randrange(len(parent_of[target]) + 1), copy.deepcopy(target))
    elif op == 3 and target in parent_of:  # move under another element (not its own subtree)
        inside = set(target.iter())
        new_parent = rng.choice([e for e in elements if e not in inside])
        parent_of[target].remove(target)
        new_parent.append(target)
    elif op == 4:
        joints = [e for e in elements if e.tag == "joint"] or [target]
        rng.choice(joints).set("type", rng.choice(JOINT_TYPES + ("spherical", "")))
    elif op == 5:
        target.tag = rng.choice(TAGS)
    else:
        target.attrib.pop(rng.choice(list(target.attrib) or ["name"]), None)
    return ET.tostring(root)


def mutate(data: bytes, max_size: int, seed: int) -> bytes:
    """libFuzzer's custom mutator: half structural changes, half atheris's own byte mutations."""
    import atheris

    rng = random.Random(seed)
    if rng.random() < 0.5:
        out = _structural(data, rng)
        if out is not None and len(out) <= max_size:
            return out
    return atheris.Mutate(data, max_size)


def _limit(lower: float = -1.0, upper: float = 1.0) -> str:
    return f'<limit lower="{lower}" upper="{upper}" effort="10" velocity="2"/>'


def _chain(kinds: list[str], extra: str = "", link_body: str = "") -> bytes:
    links = ["base"] + [f"l{i}" for i in range(1, len(kinds) + 1)]
    parts = [f'<link name="{name}">{link_body}</link>' for name in links]
    for i, kind in enumerate(kinds, 1):
        axis = ("0 0 1", "0 1 0", "1 0 0")[i % 3]
        limit = _limit() if kind in ("revolute", "prismatic") else ""
        parts.append(f'<joint name="j{i}" type="{kind}"><parent link="{links[i - 1]}"/><child link="{links[i]}"/>'
                     f'<origin xyz="0 0 0.{i}" rpy="0 0.1 0"/><axis xyz="{axis}"/>{limit}</joint>')
    return ('<?xml version="1.0"?>\n<robot name="seed">\n  ' + "\n  ".join(parts) + extra + "\n</robot>\n").encode()


def seeds() -> dict[str, bytes]:
    """The shipped iiwa and small variants of every feature the reader handles, by a descriptive name."""
    mesh = '<visual><origin xyz="0 0 0.05"/><geometry><mesh filename="{}" scale="1 1 1"/></geometry></visual>'
    box = ('<visual><geometry><box size="0.1 0.1 0.1"/></geometry><material name="m"/></visual>'
           '<collision><geometry><cylinder radius="0.05" length="0.2"/></geometry></collision>'
           '<inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>')
    branch = ('\n  <link name="finger"/>\n  <joint name="jf" type="prismatic"><parent link="l1"/><child link="finger"/>'
              f'<axis xyz="1 0 0"/>{_limit(0, 0.04)}<mimic joint="j2" multiplier="1" offset="0"/></joint>')
    return {
        "iiwa14.urdf": IIWA14_URDF.read_bytes(),
        "two-revolute.urdf": _chain(["revolute", "revolute"]),
        "prismatic-fixed.urdf": _chain(["prismatic", "revolute", "fixed"]),
        "continuous.urdf": _chain(["revolute", "continuous"]),
        "floating-planar.urdf": _chain(["floating", "planar"]),
        "branched-mimic.urdf": _chain(["revolute", "revolute"], extra=branch),
        "meshes.urdf": _chain(["revolute"], link_body=mesh.format("meshes/link.stl")),
        "package-mesh.urdf": _chain(["revolute"], link_body=mesh.format("package://arm/meshes/link.dae")),
        "primitives.urdf": _chain(["revolute", "revolute"], extra='\n  <material name="m"><color rgba="1 0 0 1"/></material>',
                                  link_body=box),
        "transmission.urdf": _chain(["revolute"], extra='\n  <transmission name="t"><joint name="j1"/></transmission>'
                                                        '\n  <gazebo reference="l1"><mu1>0.2</mu1></gazebo>'),
        "single-link.urdf": b'<robot name="one"><link name="only"/></robot>',
    }


if __name__ == "__main__":
    from harness import fuzz

    fuzz(one_input, seeds, (urdf_check, robot_module), mutator=mutate)
