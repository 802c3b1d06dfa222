"""Coverage-guided fuzzing (atheris) of the strict point-cloud reader, :func:`app.clouds.cloud_files.read_cloud_bytes`.

Every input is read as ``x.ply`` and as ``x.pcd``: it must give a float64 ``(N, 3)`` / ``(N, 6)``
array or a one-line :class:`~model.errors.DatasetError` naming the file. Any other exception, or a
numpy warning (turned into an error here), is a crash. Seeds are valid ascii and binary files
made in code. Run (atheris is not a project dependency: ``pip install atheris``)::

    python tests/fuzz/fuzz_cloud_files.py -runs=20000 [corpus_dir] [libFuzzer flags]

Without a corpus folder (or files to replay) the seeds are written to a temporary one. Importing this module only
defines :func:`one_input` and :func:`seeds`; atheris is imported and the reader instrumented by
:func:`harness.fuzz` when it runs as a script.
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from app.clouds import cloud_checks, cloud_files, pcd_files
from app.clouds.cloud_files import read_cloud_bytes
from model.errors import DatasetError

NAMES = ("x.ply", "x.pcd")


def one_input(data: bytes) -> None:
    """Read ``data`` under both names; raise AssertionError (or let the bug's own exception out) on anything but a clean result."""
    for name in NAMES:
        try:
            cloud = read_cloud_bytes(data, name)
        except DatasetError as exc:
            text = str(exc)
            if "\n" in text or not text.startswith(f"{name}: "):
                raise AssertionError(f"not a one-line message naming {name}: {text!r}") from None
            continue
        if cloud.dtype != np.float64 or cloud.ndim != 2 or cloud.shape[1] not in (3, 6) or not len(cloud):
            raise AssertionError(f"{name}: read as {cloud.dtype} {cloud.shape}")


def _points(n: int = 6) -> np.ndarray:
    rng = np.random.default_rng(n)
    return np.concatenate([rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(0.3, 1.2, (n, 1))], 1)


def _ply(fmt: str, colours: bool, faces: bool) -> bytes:
    pts = _points()
    props = ["float x", "float y", "float z"] + (["uchar red", "uchar green", "uchar blue"] if colours else [])
    head = ["ply", f"format {fmt} 1.0", "comment seed", f"element vertex {len(pts)}"] + [f"property {p}" for p in props]
    if faces:
        head += ["element face 2", "property list uchar int vertex_indices"]
    head.append("end_header\n")
    rgb = [(10 * i, 200, 255 - i) for i in range(len(pts))]
    if fmt == "ascii":
        rows = [" ".join([f"{v:.6g}" for v in p] + ([str(c) for c in rgb[i]] if colours else [])) for i, p in enumerate(pts)]
        rows += ["3 0 1 2", "4 0 1 2 3"] if faces else []
        return "\n".join(head).encode() + "\n".join(rows).encode() + b"\n"
    order = "<" if fmt == "binary_little_endian" else ">"
    body = b"".join(struct.pack(order + ("3f3B" if colours else "3f"), *p, *(rgb[i] if colours else ())) for i, p in enumerate(pts))
    if faces:
        body += struct.pack(order + "B3i", 3, 0, 1, 2) + struct.pack(order + "B4i", 4, 0, 1, 2, 3)
    return "\n".join(head).encode() + body


def _lzf_literals(raw: bytes) -> bytes:
    """A valid LZF stream of literal runs only (what the fuzzer mutates into back references)."""
    return b"".join(bytes([len(raw[i:i + 32]) - 1]) + raw[i:i + 32] for i in range(0, len(raw), 32))


def _pcd(data: str, colours: bool, organised: bool) -> bytes:
    pts = _points(8).astype(np.float32)
    if organised:
        pts[[1, 6]] = np.nan
    fields = "x y z rgb" if colours else "x y z"
    n = len(fields.split())
    width, height = (4, 2) if organised else (8, 1)
    head = (f"# .PCD v0.7 - seed\nVERSION 0.7\nFIELDS {fields}\nSIZE {' '.join(['4'] * n)}\n"
            f"TYPE F F F{' U' if colours else ''}\nCOUNT {' '.join(['1'] * n)}\nWIDTH {width}\nHEIGHT {height}\n"
            f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {width * height}\nDATA {data}\n").encode()
    rgb = np.array([(i * 30) << 16 | 128 << 8 | 7 for i in range(len(pts))], np.uint32)
    if data == "ascii":
        rows = [" ".join([f"{v:.6g}" for v in p] + ([str(int(rgb[i]))] if colours else [])) for i, p in enumerate(pts)]
        return head + "\n".join(rows).encode() + b"\n"
    records = np.zeros(len(pts), [("x", "<f4"), ("y", "<f4"), ("z", "<f4")] + ([("rgb", "<u4")] if colours else []))
    for i, axis in enumerate("xyz"):
        records[axis] = pts[:, i]
    if colours:
        records["rgb"] = rgb
    if data == "binary":
        return head + records.tobytes()
    raw = b"".join(records[f].tobytes() for f in records.dtype.names)  # field after field
    packed = _lzf_literals(raw)
    return head + struct.pack("<II", len(packed), len(raw)) + packed


def seeds() -> dict[str, bytes]:
    """Small valid files of every supported kind, by a descriptive name."""
    out = {}
    for fmt in ("ascii", "binary_little_endian", "binary_big_endian"):
        for colours in (False, True):
            out[f"{fmt}{'-rgb' if colours else ''}.ply"] = _ply(fmt, colours, faces=False)
        out[f"{fmt}-faces.ply"] = _ply(fmt, True, faces=True)
    for data in ("ascii", "binary", "binary_compressed"):
        for colours in (False, True):
            out[f"{data}{'-rgb' if colours else ''}.pcd"] = _pcd(data, colours, organised=False)
        out[f"{data}-organised.pcd"] = _pcd(data, True, organised=True)
    return out


if __name__ == "__main__":
    from harness import fuzz

    fuzz(one_input, seeds, (cloud_files, cloud_checks, pcd_files))
