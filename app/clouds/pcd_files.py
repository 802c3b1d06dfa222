"""The strict ``.pcd`` reader (``DATA ascii``, ``binary``, ``binary_compressed`` with its LZF decoder);
:mod:`app.clouds.cloud_files` has the rules and is what callers use.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from model.errors import DatasetError

from app.clouds import cloud_checks as checks
from app.clouds.cloud_checks import MAX_CLOUD_BYTES

LZF_MAX_RATIO = 88  # one 3-byte LZF back reference writes at most 264 bytes
PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
PCD_WANTED = ("x", "y", "z", "rgb", "rgba", "r", "g", "b")
PCD_SIZES = {"F": (4, 8), "I": (1, 2, 4, 8), "U": (1, 2, 4, 8)}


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
    lines, offset = checks.header(data, name, "PCD", lambda line: line.split()[:1] == ["DATA"])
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
    sizes = [checks.count(w, "a PCD SIZE", name) for w in values["SIZE"]]
    counts = [checks.count(w, "a PCD COUNT", name) for w in counts_words]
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
    width = checks.count(values["WIDTH"][0], "the PCD WIDTH", name)
    height = checks.count(values["HEIGHT"][0], "the PCD HEIGHT", name)
    points = width * height
    if "POINTS" in values:
        declared = checks.count(values["POINTS"][0], "the PCD POINTS", name) if len(values["POINTS"]) == 1 else -1
        if declared != points:
            raise DatasetError(name, f"the PCD header's POINTS {' '.join(values['POINTS'])[:30]!r} is not WIDTH x HEIGHT ({width} x {height})")
    if points == 0:
        raise DatasetError(name, "the PCD header declares 0 points")
    mode = values["DATA"]
    if mode not in (["ascii"], ["binary"], ["binary_compressed"]):
        raise DatasetError(name, f"unknown PCD DATA {' '.join(mode)[:30]!r} (expected ascii, binary or binary_compressed)")
    return _PcdHeader(fields, sizes, types, counts, points, mode[0], offset)


def read_pcd(data: bytes, name: str) -> np.ndarray:
    head = _pcd_header(data, name)
    if head.offset >= len(data):
        raise DatasetError(name, f"no data: the header declares {head.points} points but nothing follows it")
    if head.data == "ascii":
        rows = checks.ascii_rows(data, head.offset)
        if len(rows) != head.points:
            raise DatasetError(name, f"the header declares {head.points} points but the file holds {len(rows)} ascii rows")
        values = checks.parse_rows(rows, sum(head.counts), "points", name)
        starts = np.cumsum([0] + head.counts)
        return _pcd_cloud(head, {head.fields[i]: values[:, starts[i]] for i in head.wanted()}, ascii=True)
    have = len(data) - head.offset
    if head.data == "binary":
        need = head.points * head.record
        if need > have:
            raise DatasetError(name, f"truncated: the header declares {head.points} points of {head.record} bytes ({need} bytes) "
                                     f"but the file holds {have} bytes of data")
        checks.check_trailing(have - need, head.record, name)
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
    checks.check_trailing(have - 8 - packed, head.record, name)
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
