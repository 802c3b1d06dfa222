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

import io
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path

import numpy as np

from model.errors import DatasetError

MAX_CLOUD_BYTES = 512 * 1024 * 1024
MAX_HEADER_BYTES = 1024 * 1024
MAX_COORD = 1000.0  # metres; anything larger is not a camera-frame cloud
TINY = 1e-30
LZF_MAX_RATIO = 88  # one 3-byte LZF back reference writes at most 264 bytes

PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
PLY_FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}
PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
PCD_WANTED = ("x", "y", "z", "rgb", "rgba", "r", "g", "b")
PCD_SIZES = {"F": (4, 8), "I": (1, 2, 4, 8), "U": (1, 2, 4, 8)}
_COUNT = re.compile(r"[0-9]{1,18}")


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
        cloud = _read_pcd(data, name)
    else:
        raise DatasetError(name, f"unknown point-cloud format {suffix or '(no suffix)'!r} (expected .ply or .pcd)")
    _check_coordinates(cloud[:, :3], name)
    return cloud


# --- shared pieces ---------------------------------------------------------------------------


def _header(data: bytes, name: str, kind: str, is_last: Callable[[str], bool]) -> tuple[list[str], int]:
    """The header's lines (latin-1, stripped) up to the one ``is_last`` accepts, and the offset of the data after it."""
    lines: list[str] = []
    pos = 0
    limit = min(len(data), MAX_HEADER_BYTES)
    while pos < limit:
        end = data.find(b"\n", pos, limit)
        stop = limit if end < 0 else end
        line = data[pos:stop].decode("latin-1").strip()
        lines.append(line)
        pos = stop + 1
        if is_last(line):
            return lines, min(pos, len(data))
        if end < 0:
            break
    if len(data) > MAX_HEADER_BYTES:
        raise DatasetError(name, f"no end of the {kind} header in its first {MAX_HEADER_BYTES} bytes")
    raise DatasetError(name, f"the {kind} header never ends (cut short, or not a {kind} file)")


def _count(word: str, what: str, name: str) -> int:
    """A non-negative decimal count from the header."""
    if not _COUNT.fullmatch(word):
        raise DatasetError(name, f"{what} must be a non-negative whole number, got {word[:30]!r}")
    return int(word)


def _parse_rows(rows: list[bytes], width: int, what: str, name: str) -> np.ndarray:
    """Ascii rows of exactly ``width`` numbers each -> float64 ``(len(rows), width)``."""
    try:  # numpy's C parser first; on any complaint or doubt the careful one below decides and names the problem
        values = np.loadtxt(io.BytesIO(b"\n".join(rows)), np.float64, comments=None, ndmin=2)
        if values.shape == (len(rows), width):
            return values
    except ValueError:
        pass
    split = [row.split() for row in rows]
    for i, tokens in enumerate(split):
        if len(tokens) != width:
            raise DatasetError(name, f"ascii row {i + 1} of the {what} holds {len(tokens)} value{'s' * (len(tokens) != 1)}, "
                                     f"the header declares {width}")
    try:
        flat = np.fromiter(map(float, chain.from_iterable(split)), np.float64, count=len(rows) * width)
    except ValueError:
        for i, tokens in enumerate(split):
            for value in tokens:
                try:
                    float(value)
                except ValueError:
                    raise DatasetError(name, f"ascii row {i + 1} of the {what}: {value[:30].decode('latin-1')!r} is not a number") from None
        raise  # pragma: no cover  (float() failed on the whole but on no single value)
    return flat.reshape(len(rows), width)


def _ascii_rows(data: bytes, start: int) -> list[bytes]:
    """The non-blank lines after ``start``."""
    return [line for line in data[start:].split(b"\n") if line.strip()]


def _check_trailing(extra: int, record: int, name: str) -> None:
    """Refuse trailing bytes after the declared data unless fewer than one record (see the module's rules)."""
    if extra >= max(record, 1):
        raise DatasetError(name, f"{extra} bytes follow the data the header declares (records are {record} bytes): "
                                 "the header's count does not match the file")


def _check_coordinates(xyz: np.ndarray, name: str) -> None:
    """No finite point, absurd magnitudes or subnormal garbage -> DatasetError (NaN rows are allowed)."""
    if not np.isfinite(xyz).all(1).any():
        raise DatasetError(name, f"no finite point: all {len(xyz)} points have NaN or infinite coordinates")
    values = np.abs(xyz[np.isfinite(xyz)])
    biggest = float(values.max())
    if biggest > MAX_COORD:
        raise DatasetError(name, f"absurd coordinates: a value of magnitude {biggest:.3g} is over {MAX_COORD:g} m "
                                 "(not a cloud in metres, or garbage data)")
    tiny = (values > 0) & (values < TINY)
    if 2 * int(tiny.sum()) > values.size:
        raise DatasetError(name, f"garbage coordinates: {int(tiny.sum())} of {values.size} values are nonzero but below "
                                 f"{TINY:g} in magnitude (e.g. {float(values[tiny][0]):.3g}), not a real cloud")


def _columns(records: np.ndarray, names: list[str]) -> np.ndarray:
    """Named fields of a structured array -> float64 ``(N, len(names))``."""
    with np.errstate(invalid="ignore"):  # a signalling NaN in the file becomes a quiet one, without a warning
        return np.stack([records[n].astype(np.float64) for n in names], 1)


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
    lines, offset = _header(data, name, "PLY", lambda line: line == "end_header")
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
            elements.append(_Element(words[1], _count(words[2], f"the count of element {words[1][:30]!r}", name)))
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
    rows = _ascii_rows(data, offset)
    at = 0
    cloud = None
    for element in elements:
        left = len(rows) - at
        if element.name == "vertex":
            if left < element.count:
                raise DatasetError(name, f"the header declares {element.count} vertices but the file holds {left} ascii rows for them")
            values = _parse_rows(rows[at:at + element.count], len(element.props), "vertices", name)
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
            cloud = _columns(np.frombuffer(data, layout, element.count, pos), wanted)
        elif need > have:
            raise DatasetError(name, f"truncated: the header declares {element.count} {element.name[:30]!r} rows of {size} bytes "
                                     f"({need} bytes) but {have} bytes are left for them")
        pos += need
    _check_trailing(len(data) - pos, record, name)
    assert cloud is not None
    return cloud


# --- PCD -------------------------------------------------------------------------------------


@dataclass
class _PcdHeader:
    fields: list[str]
    sizes: list[int]
    types: list[str]
    counts: list[int]
    points: int
    data: str
    offset: int

    @property
    def record(self) -> int:
        return sum(s * c for s, c in zip(self.sizes, self.counts))

    def wanted(self) -> list[int]:
        """The indices of the fields we read: x y z and the colour ones (others are skipped)."""
        return [i for i, f in enumerate(self.fields) if f in PCD_WANTED and self.counts[i] == 1]

    def dtype(self, i: int) -> str:
        """Field ``i``'s numpy type (PCD binary data is little-endian)."""
        return "<" + {"F": "f", "I": "i", "U": "u"}[self.types[i]] + str(self.sizes[i])


def _pcd_header(data: bytes, name: str) -> _PcdHeader:
    lines, offset = _header(data, name, "PCD", lambda line: line.split()[:1] == ["DATA"])
    values: dict[str, list[str]] = {}
    for number, line in enumerate(lines, start=1):
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        if words[0] not in PCD_KEYS:
            if not values:
                raise DatasetError(name, f"not a PCD file (line {number} is {line[:40]!r}, expected VERSION or FIELDS)")
            raise DatasetError(name, f"header line {number} is not a PCD header line: {line[:60]!r}")
        if words[0] in values:
            raise DatasetError(name, f"the PCD header has {words[0]} twice")
        values[words[0]] = words[1:]
    for key in ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT"):
        if key not in values:
            raise DatasetError(name, f"the PCD header has no {key} line")
    fields = values["FIELDS"]
    counts_words = values.get("COUNT", ["1"] * len(fields))
    if not fields or not (len(fields) == len(values["SIZE"]) == len(values["TYPE"]) == len(counts_words)):
        raise DatasetError(name, f"the PCD header's FIELDS, SIZE, TYPE and COUNT have different lengths "
                                 f"({len(fields)}, {len(values['SIZE'])}, {len(values['TYPE'])}, {len(counts_words)})")
    named = [f for f in fields if f != "_"]  # "_" marks padding, and may repeat
    if len(set(named)) != len(named):
        raise DatasetError(name, "the PCD header names a field twice")
    sizes = [_count(w, "a PCD SIZE", name) for w in values["SIZE"]]
    counts = [_count(w, "a PCD COUNT", name) for w in counts_words]
    types = values["TYPE"]
    for f, t, s, c in zip(fields, types, sizes, counts):
        if t not in PCD_SIZES or s not in PCD_SIZES[t]:
            raise DatasetError(name, f"PCD field {f[:30]!r} has an unsupported TYPE/SIZE {t[:5]!r}/{s} (F 4 or 8; I or U 1, 2, 4 or 8)")
        if c < 1:
            raise DatasetError(name, f"PCD field {f[:30]!r} has COUNT 0")
    for axis in "xyz":
        if axis not in fields or counts[fields.index(axis)] != 1:
            raise DatasetError(name, "the PCD header has no x, y and z fields of COUNT 1")
    if len(values["WIDTH"]) != 1 or len(values["HEIGHT"]) != 1:
        raise DatasetError(name, "the PCD WIDTH and HEIGHT lines must hold one number each")
    width = _count(values["WIDTH"][0], "the PCD WIDTH", name)
    height = _count(values["HEIGHT"][0], "the PCD HEIGHT", name)
    points = width * height
    if "POINTS" in values:
        declared = _count(values["POINTS"][0], "the PCD POINTS", name) if len(values["POINTS"]) == 1 else -1
        if declared != points:
            raise DatasetError(name, f"the PCD header's POINTS {' '.join(values['POINTS'])[:30]!r} is not WIDTH x HEIGHT ({width} x {height})")
    if points == 0:
        raise DatasetError(name, "the PCD header declares 0 points")
    mode = values["DATA"]
    if mode not in (["ascii"], ["binary"], ["binary_compressed"]):
        raise DatasetError(name, f"unknown PCD DATA {' '.join(mode)[:30]!r} (expected ascii, binary or binary_compressed)")
    return _PcdHeader(fields, sizes, types, counts, points, mode[0], offset)


def _read_pcd(data: bytes, name: str) -> np.ndarray:
    head = _pcd_header(data, name)
    if head.offset >= len(data):
        raise DatasetError(name, f"no data: the header declares {head.points} points but nothing follows it")
    if head.data == "ascii":
        rows = _ascii_rows(data, head.offset)
        if len(rows) != head.points:
            raise DatasetError(name, f"the header declares {head.points} points but the file holds {len(rows)} ascii rows")
        values = _parse_rows(rows, sum(head.counts), "points", name)
        starts = np.cumsum([0] + head.counts)
        return _pcd_cloud(head, {head.fields[i]: values[:, starts[i]] for i in head.wanted()}, ascii=True)
    have = len(data) - head.offset
    if head.data == "binary":
        need = head.points * head.record
        if need > have:
            raise DatasetError(name, f"truncated: the header declares {head.points} points of {head.record} bytes ({need} bytes) "
                                     f"but the file holds {have} bytes of data")
        _check_trailing(have - need, head.record, name)
        offsets = np.cumsum([0] + [s * c for s, c in zip(head.sizes, head.counts)])
        wanted = head.wanted()
        layout = np.dtype({"names": [head.fields[i] for i in wanted], "formats": [head.dtype(i) for i in wanted],
                           "offsets": [int(offsets[i]) for i in wanted], "itemsize": head.record})
        records = np.frombuffer(data, layout, head.points, head.offset)
        return _pcd_cloud(head, {head.fields[i]: records[head.fields[i]] for i in wanted})
    return _pcd_cloud(head, _pcd_compressed(data, name, head))


def _pcd_compressed(data: bytes, name: str, head: _PcdHeader) -> dict[str, np.ndarray]:
    """``binary_compressed``: two little-endian uint32 sizes, then LZF data holding each field's values in turn."""
    have = len(data) - head.offset
    if have < 8:
        raise DatasetError(name, f"truncated: binary_compressed data needs an 8-byte size header, the file holds {have} bytes after its header")
    packed, unpacked = struct.unpack_from("<II", data, head.offset)
    need = head.points * head.record
    if packed > have - 8:
        raise DatasetError(name, f"truncated: the compressed block is {packed} bytes but the file holds {have - 8} after its sizes")
    if unpacked != need:
        raise DatasetError(name, f"the header declares {head.points} points of {head.record} bytes ({need} bytes) "
                                 f"but the compressed block says it unpacks to {unpacked} bytes")
    if unpacked > LZF_MAX_RATIO * packed or unpacked > MAX_CLOUD_BYTES:
        raise DatasetError(name, f"a compressed block of {packed} bytes cannot hold {unpacked} bytes of points")
    _check_trailing(have - 8 - packed, head.record, name)
    raw = _lzf_decompress(data[head.offset + 8:head.offset + 8 + packed], unpacked, name)
    columns, at = {}, 0
    wanted = head.wanted()
    for i, f in enumerate(head.fields):
        if i in wanted:
            columns[f] = np.frombuffer(raw, head.dtype(i), head.points, at)
        at += head.points * head.sizes[i] * head.counts[i]
    return columns


def _lzf_decompress(src: bytes, size: int, name: str) -> bytes:
    """LZF (liblzf, as PCL writes it) -> exactly ``size`` bytes; a corrupt stream is a DatasetError."""
    out = bytearray(size)
    ip = op = 0
    while ip < len(src):
        ctrl = src[ip]
        ip += 1
        if ctrl < 32:  # a run of ctrl + 1 literal bytes
            n = ctrl + 1
            if ip + n > len(src) or op + n > size:
                raise DatasetError(name, "corrupt binary_compressed data (a literal run goes past the end)")
            out[op:op + n] = src[ip:ip + n]
            ip += n
        else:  # a back reference
            n = ctrl >> 5
            if n == 7:
                if ip >= len(src):
                    raise DatasetError(name, "corrupt binary_compressed data (cut inside a back reference)")
                n += src[ip]
                ip += 1
            n += 2
            if ip >= len(src):
                raise DatasetError(name, "corrupt binary_compressed data (cut inside a back reference)")
            ref = op - ((ctrl & 0x1F) << 8) - src[ip] - 1
            ip += 1
            if ref < 0 or op + n > size:
                raise DatasetError(name, "corrupt binary_compressed data (a back reference points outside the data)")
            if ref + n <= op:
                out[op:op + n] = out[ref:ref + n]
            else:  # overlapping copy: the pattern of the last op - ref bytes repeats
                pattern = bytes(out[ref:op])
                out[op:op + n] = (pattern * (n // len(pattern) + 1))[:n]
        op += n
    if op != size:
        raise DatasetError(name, f"corrupt binary_compressed data (unpacks to {op} bytes, {size} declared)")
    return bytes(out)


def _pcd_cloud(head: _PcdHeader, columns: dict[str, np.ndarray], ascii: bool = False) -> np.ndarray:
    """x y z (and colours, from packed rgb/rgba or r g b) -> float64 ``(N, 3 or 6)``."""
    with np.errstate(invalid="ignore", over="ignore"):  # signalling NaNs turn quiet; huge floats have no uint32 value
        xyz = [np.asarray(columns[a], np.float64) for a in "xyz"]
        packed = next((f for f in ("rgb", "rgba") if f in columns and head.sizes[head.fields.index(f)] == 4), None)
        if packed is not None:
            bits = _packed_bits(columns[packed], head.types[head.fields.index(packed)], ascii)
            rgb = [((bits >> shift) & 0xFF).astype(np.float64) for shift in (16, 8, 0)]
        elif all(c in columns for c in "rgb"):
            rgb = [np.asarray(columns[c], np.float64) for c in "rgb"]
        else:
            rgb = []
    return np.stack(xyz + rgb, 1)


def _packed_bits(value: np.ndarray, type_: str, ascii: bool) -> np.ndarray:
    """A packed colour field -> its uint32 bits ``0x??RRGGBB``."""
    if ascii and type_ == "F":
        # the float's own bits, except that PCL writes a float rgb as its uint32 value in ascii
        bits = value.astype(np.float32).view(np.uint32)
        whole = np.isfinite(value) & (value >= 1) & (value < 2**32) & (value == np.floor(value))
        bits[whole] = value[whole].astype(np.uint32)
        return bits
    if ascii:
        whole = np.clip(np.nan_to_num(value, nan=0.0, posinf=0.0, neginf=0.0), -(2**31), 2**32 - 1)
        return (whole.astype(np.int64) & 0xFFFFFFFF).astype(np.uint32)
    return value.view(np.uint32) if value.dtype.kind == "f" else value.astype(np.uint32)
