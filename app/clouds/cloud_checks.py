"""What the strict ``.ply`` and ``.pcd`` readers share: header lines, counts, ascii rows, and the checks
on what was read (trailing bytes, coordinates that make sense). Each problem is a one-line
:class:`~model.errors.DatasetError` naming the file; :mod:`app.clouds.cloud_files` has the rules.
"""

from __future__ import annotations

import io
import re
from collections.abc import Callable
from itertools import chain

import numpy as np

from model.errors import DatasetError

MAX_CLOUD_BYTES = 512 * 1024 * 1024
MAX_HEADER_BYTES = 1024 * 1024
MAX_COORD = 1000.0  # metres; anything larger is not a camera-frame cloud
TINY = 1e-30
_COUNT = re.compile(r"[0-9]{1,18}")


def header(data: bytes, name: str, kind: str, is_last: Callable[[str], bool]) -> tuple[list[str], int]:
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


def count(word: str, what: str, name: str) -> int:
    """A non-negative decimal count from the header."""
    if not _COUNT.fullmatch(word):
        raise DatasetError(name, f"{what} must be a non-negative whole number, got {word[:30]!r}")
    return int(word)


def parse_rows(rows: list[bytes], width: int, what: str, name: str) -> np.ndarray:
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


def ascii_rows(data: bytes, start: int) -> list[bytes]:
    """The non-blank lines after ``start``."""
    return [line for line in data[start:].split(b"\n") if line.strip()]


def check_trailing(extra: int, record: int, name: str) -> None:
    """Refuse trailing bytes after the declared data unless fewer than one record (see the module's rules)."""
    if extra >= max(record, 1):
        raise DatasetError(name, f"{extra} bytes follow the data the header declares (records are {record} bytes): "
                                 "the header's count does not match the file")


def check_coordinates(xyz: np.ndarray, name: str) -> None:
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


def columns(records: np.ndarray, names: list[str]) -> np.ndarray:
    """Named fields of a structured array -> float64 ``(N, len(names))``."""
    with np.errstate(invalid="ignore"):  # a signalling NaN in the file becomes a quiet one, without a warning
        return np.stack([records[n].astype(np.float64) for n in names], 1)
