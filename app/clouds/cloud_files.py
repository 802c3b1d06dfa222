"""Reading ``.ply`` and ``.pcd`` point clouds strictly: the data must match what the header declares.

Open3D warns on stderr and still returns a full-size array (of garbage) for a file cut short or a
header without its data. Here the header is parsed first, the declared size is compared with the
bytes present before anything is allocated, and the coordinates are checked for sense. Every
problem is a :class:`~model.errors.DatasetError`: one line that names the file and the problem.

What is read:

* PLY ``ascii 1.0``, ``binary_little_endian 1.0`` and ``binary_big_endian 1.0``. The ``vertex``
  element needs scalar ``x y z``; ``red green blue`` give colours; other vertex properties
  (normals, alpha, ...) are ignored and other elements (faces, edges) are read past.
* PCD ``DATA ascii``, ``binary`` and ``binary_compressed`` (LZF). ``x y z`` need COUNT 1; colours
  come from a packed ``rgb``/``rgba`` field (float or integer bits) or from ``r g b`` fields.
* The result is float64 ``(N, 3)`` xyz or ``(N, 6)`` xyz + rgb, colours as stored: 0..255 for
  integer or packed colours, the written floats otherwise.

The rules:

* Binary data shorter than the declared count x record size is refused (truncated, or a header
  with no data). Trailing bytes after the declared data are tolerated only when they are fewer
  than one vertex record (a newline or padding; no whole point can hide there); more is refused,
  since the header then under-declares its data.
* Ascii data must hold exactly the declared number of rows, each with the declared number of
  numbers; blank lines are skipped. Rows of other PLY elements are counted, not parsed.
* Non-finite points (NaN where a depth sensor saw nothing, in organised clouds) are kept: the
  pipeline drops them. Refused: a cloud with no finite point, any finite |coordinate| over
  1000 m, and a cloud whose finite coordinates are mostly nonzero but below 1e-30 in magnitude
  (subnormal garbage from memory that was never written).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from model.errors import DatasetError

from app.clouds import cloud_checks as checks
from app.clouds.cloud_checks import MAX_CLOUD_BYTES  # the readers' cap (app.clouds.scene_sources imports it from here)
from app.clouds.pcd_files import read_pcd

PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
PLY_FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}


def read_capped_bytes(path: Path) -> bytes:
    """A cloud file's bytes; an empty file or one over :data:`MAX_CLOUD_BYTES` is refused before reading."""
    size = path.stat().st_size
    if size == 0:
        raise DatasetError(path.name, "empty file")
    if size > MAX_CLOUD_BYTES:
        raise DatasetError(path.name, f"{size} bytes is more than the {MAX_CLOUD_BYTES} a point cloud may have")
    return path.read_bytes()


def read_cloud_file(path: Path) -> np.ndarray:
    """A ``.ply`` / ``.pcd`` file -> float64 ``(N, 3)`` or ``(N, 6)`` (see the module's rules)."""
    return read_cloud_bytes(read_capped_bytes(path), path.name)


def read_cloud_bytes(data: bytes, name: str) -> np.ndarray:
    """``.ply`` / ``.pcd`` bytes -> float64 ``(N, 3)`` or ``(N, 6)``; ``name`` (its suffix picks the format) is in every error."""
    if not data:
        raise DatasetError(name, "empty file")
    if len(data) > MAX_CLOUD_BYTES:
        raise DatasetError(name, f"{len(data)} bytes is more than the {MAX_CLOUD_BYTES} a point cloud may have")
    suffix = Path(name).suffix.lower()
    if suffix == ".ply":
        cloud = _read_ply(data, name)
    elif suffix == ".pcd":
        cloud = read_pcd(data, name)
    else:
        raise DatasetError(name, f"unknown point-cloud format {suffix or '(no suffix)'!r} (expected .ply or .pcd)")
    checks.check_coordinates(cloud[:, :3], name)
    return cloud


# --- PLY -------------------------------------------------------------------------------------


@dataclass
class _Property:
    name: str
    type: str  # numpy code without byte order, e.g. "f4"
    count_type: str | None = None  # the list length's type; None for a scalar


@dataclass
class _Element:
    name: str
    count: int
    props: list[_Property] = field(default_factory=list)


def _ply_header(data: bytes, name: str) -> tuple[str, list[_Element], int]:
    """Parse a PLY header -> (byte order or "" for ascii, elements, data offset)."""
    if not data.startswith(b"ply") or data[3:4] not in (b"\n", b"\r"):
        raise DatasetError(name, "not a PLY file (it does not start with a 'ply' line)")
    lines, offset = checks.header(data, name, "PLY", lambda line: line == "end_header")
    words = lines[1].split() if len(lines) > 1 else []
    if len(words) != 3 or words[0] != "format":
        raise DatasetError(name, f"the PLY header's second line must be 'format <type> 1.0', got {lines[1][:40]!r}")
    if words[1] not in PLY_FORMATS:
        raise DatasetError(name, f"unknown PLY format {words[1][:30]!r} (expected ascii, binary_little_endian or binary_big_endian)")
    if words[2] != "1.0":
        raise DatasetError(name, f"unsupported PLY version {words[2][:10]!r} (only 1.0)")
    order = PLY_FORMATS[words[1]]
    elements: list[_Element] = []
    for number, line in enumerate(lines[2:-1], start=3):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "element" and len(words) == 3:
            if any(e.name == words[1] for e in elements):
                raise DatasetError(name, f"the PLY header declares element {words[1][:30]!r} twice")
            elements.append(_Element(words[1], checks.count(words[2], f"the count of element {words[1][:30]!r}", name)))
        elif words[0] == "property" and elements and len(words) in (3, 5):
            element = elements[-1]
            types = words[2:-1] if words[1] == "list" else words[1:2]
            if (words[1] == "list") != (len(words) == 5) or any(t not in PLY_TYPES for t in types):
                raise DatasetError(name, f"header line {number}: unknown PLY property type in {line[:60]!r}")
            if any(p.name == words[-1] for p in element.props):
                raise DatasetError(name, f"element {element.name[:30]!r} declares property {words[-1][:30]!r} twice")
            if len(types) == 2:
                if PLY_TYPES[types[0]][0] == "f":
                    raise DatasetError(name, f"header line {number}: a list length must be an integer type, got {types[0]!r}")
                element.props.append(_Property(words[-1], PLY_TYPES[types[1]], PLY_TYPES[types[0]]))
            else:
                element.props.append(_Property(words[-1], PLY_TYPES[types[0]]))
        else:
            raise DatasetError(name, f"header line {number} is not a PLY header line: {line[:60]!r}")
    vertex = next((e for e in elements if e.name == "vertex"), None)
    if vertex is None:
        raise DatasetError(name, "the PLY header declares no 'vertex' element")
    scalars = {p.name for p in vertex.props if p.count_type is None}
    if not {"x", "y", "z"} <= scalars:
        raise DatasetError(name, "the PLY vertex element has no scalar x, y and z properties")
    if len(scalars) != len(vertex.props):
        raise DatasetError(name, "a list property in the PLY vertex element is not supported")
    if vertex.count == 0:
        raise DatasetError(name, "the PLY header declares 0 vertices")
    return order, elements, offset


def _ply_wanted(vertex: _Element) -> list[str]:
    """The vertex properties we return: x y z, then red green blue when all three are there."""
    names = {p.name for p in vertex.props}
    return ["x", "y", "z"] + (["red", "green", "blue"] if {"red", "green", "blue"} <= names else [])


def _read_ply(data: bytes, name: str) -> np.ndarray:
    order, elements, offset = _ply_header(data, name)
    if offset >= len(data):
        vertex = next(e for e in elements if e.name == "vertex")
        raise DatasetError(name, f"no data: the header declares {vertex.count} vertices but nothing follows it")
    if order:
        return _read_ply_binary(data, name, order, elements, offset)
    return _read_ply_ascii(data, name, elements, offset)


def _read_ply_ascii(data: bytes, name: str, elements: list[_Element], offset: int) -> np.ndarray:
    rows = checks.ascii_rows(data, offset)
    at = 0
    cloud = None
    for element in elements:
        left = len(rows) - at
        if element.name == "vertex":
            if left < element.count:
                raise DatasetError(name, f"the header declares {element.count} vertices but the file holds {left} ascii rows for them")
            values = checks.parse_rows(rows[at:at + element.count], len(element.props), "vertices", name)
            index = {p.name: i for i, p in enumerate(element.props)}
            cloud = values[:, [index[n] for n in _ply_wanted(element)]]
        elif left < element.count:
            raise DatasetError(name, f"the header declares {element.count} {element.name[:30]!r} rows "
                                     f"but the file holds {left} after the earlier elements")
        at += element.count
    if at < len(rows):
        raise DatasetError(name, f"{len(rows) - at} ascii rows follow the {at} the header declares: "
                                 "the header's counts do not match the file")
    assert cloud is not None  # the header check guarantees a vertex element
    return cloud


def _skip_list_rows(data: bytes, name: str, order: str, element: _Element, pos: int) -> int:
    """The offset after ``element``'s rows when some of its properties are lists (faces)."""
    sizes = [(np.dtype(p.type).itemsize, np.dtype(p.count_type).itemsize if p.count_type else 0) for p in element.props]
    least = sum(count if count else size for size, count in sizes)
    if element.count * least > len(data) - pos:
        raise DatasetError(name, f"truncated: the header declares {element.count} {element.name[:30]!r} rows of at least {least} bytes "
                                 f"but {len(data) - pos} bytes are left for them")
    if element.count == 0:
        return pos
    # fast path: every row laid out like the first (all triangles), checked with one strided view per list
    at, lengths = pos, []
    for prop, (size, csize) in zip(element.props, sizes):
        if csize and at + csize <= len(data):
            n = int(np.frombuffer(data, order + prop.count_type, 1, at)[0])
            lengths.append((prop, at - pos, n))
            at += csize + max(n, 0) * size
        else:
            at += size + csize
    row = at - pos
    lists = sum(1 for _, csize in sizes if csize)
    if (len(lengths) == lists and all(n >= 0 for _, _, n in lengths) and pos + element.count * row <= len(data)
            and all((np.ndarray((element.count,), order + p.count_type, data, pos + o, (row,)) == n).all() for p, o, n in lengths)):
        return pos + element.count * row
    for _ in range(element.count):  # mixed list lengths: walk the rows
        for prop, (size, csize) in zip(element.props, sizes):
            if csize:
                if pos + csize > len(data):
                    raise DatasetError(name, f"truncated: the data ends inside the {element.count} {element.name[:30]!r} rows")
                n = struct.unpack_from(order + np.dtype(prop.count_type).char, data, pos)[0]
                if n < 0:
                    raise DatasetError(name, f"a {element.name[:30]!r} row holds a negative list length ({n})")
                pos += csize + n * size
            else:
                pos += size
        if pos > len(data):
            raise DatasetError(name, f"truncated: the data ends inside the {element.count} {element.name[:30]!r} rows")
    return pos


def _read_ply_binary(data: bytes, name: str, order: str, elements: list[_Element], offset: int) -> np.ndarray:
    pos = offset
    cloud = None
    record = 0
    for element in elements:
        if any(p.count_type for p in element.props):
            pos = _skip_list_rows(data, name, order, element, pos)
            continue
        size = sum(np.dtype(p.type).itemsize for p in element.props)
        need, have = element.count * size, len(data) - pos
        if element.name == "vertex":
            record = size
            if need > have:
                raise DatasetError(name, f"truncated: the header declares {element.count} vertices of {size} bytes ({need} bytes) "
                                         f"but the file holds {have} bytes of data for them")
            offsets = np.cumsum([0] + [np.dtype(p.type).itemsize for p in element.props])
            props = {p.name: (p, int(o)) for p, o in zip(element.props, offsets)}
            wanted = _ply_wanted(element)
            layout = np.dtype({"names": wanted, "formats": [order + props[n][0].type for n in wanted],
                               "offsets": [props[n][1] for n in wanted], "itemsize": size})
            cloud = checks.columns(np.frombuffer(data, layout, element.count, pos), wanted)
        elif need > have:
            raise DatasetError(name, f"truncated: the header declares {element.count} {element.name[:30]!r} rows of {size} bytes "
                                     f"({need} bytes) but {have} bytes are left for them")
        pos += need
    checks.check_trailing(len(data) - pos, record, name)
    assert cloud is not None
    return cloud
