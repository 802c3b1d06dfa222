"""Where a dataset's files are read from: a folder or a ``<kind>.zip``, each read size-capped and contained.

A folder refuses links that lead outside the dataset root; a zip refuses members outside its
folder, members that declare or inflate past :data:`MAX_FILE_BYTES`, and zip-bomb ratios.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import NamedTuple

from model.errors import DatasetError

MAX_FILE_BYTES = 256 * 1024 * 1024  # no single dataset file is near this; anything larger is refused
MAX_ZIP_RATIO = 200  # a member that inflates more than this is treated as a zip bomb


class Problem(NamedTuple):
    """A file that could not be used, and why."""

    file: str
    reason: str


class FolderSource:
    """Files of one kind in a folder; refuses links that lead outside the dataset root."""

    def __init__(self, folder: Path, root: Path) -> None:
        self.folder = folder
        self.root = root.resolve()

    def label(self, name: str) -> str:
        return str(self.folder / name)

    def names(self) -> list[str]:
        with os.scandir(self.folder) as it:
            return [e.name for e in it if not e.name.startswith(".")]

    def stamp(self, name: str) -> str:
        """Size and modification time of a file ("" when it cannot be read): tells a changed file from the one seen."""
        try:
            st = (self.folder / name).stat()
        except OSError:
            return ""
        return f"{st.st_size}:{st.st_mtime_ns}"

    def read(self, name: str) -> bytes:
        path = self.folder / name
        label = str(path)
        try:
            real = path.resolve(strict=True)
        except (OSError, RuntimeError) as exc:
            raise DatasetError(label, f"cannot open ({exc.__class__.__name__})") from None
        if not real.is_relative_to(self.root):
            raise DatasetError(label, "refused: link points outside the dataset root")
        if not real.is_file():
            raise DatasetError(label, "not a regular file")
        size = real.stat().st_size
        if size > MAX_FILE_BYTES:
            raise DatasetError(label, f"refused: {size} bytes is larger than any dataset file")
        try:
            return real.read_bytes()
        except OSError as exc:
            raise DatasetError(label, f"cannot read ({exc.strerror or exc})") from None


class ZipSource:
    """Files of one kind inside ``<kind>.zip``, members under ``<kind>/``; traversal and bombs refused."""

    def __init__(self, path: Path, kind: str) -> None:
        self.path = path
        self.kind = kind
        try:
            self._zip = zipfile.ZipFile(path)
        except (zipfile.BadZipFile, OSError) as exc:
            raise DatasetError(str(path), f"not a readable zip ({exc})") from None
        self._members: dict[str, zipfile.ZipInfo] = {}
        self.bad_members: list[Problem] = []
        for info in self._zip.infolist():
            if info.is_dir():
                continue
            parts = info.filename.replace("\\", "/").split("/")
            if info.filename.startswith("/") or ".." in parts or (len(parts) > 1 and parts[0] != kind) or len(parts) > 2:
                self.bad_members.append(Problem(self.label(info.filename), "refused zip member outside its folder"))
                continue
            self._members[parts[-1]] = info

    def label(self, name: str) -> str:
        return f"{self.path}:{self.kind}/{name}" if "/" not in name else f"{self.path}:{name}"

    def names(self) -> list[str]:
        return [n for n in self._members if not n.startswith(".")]

    def stamp(self, name: str) -> str:
        """Size and CRC of a member: tells a changed file from the one seen."""
        info = self._members.get(name)
        return "" if info is None else f"{info.file_size}:{info.CRC}"

    def read(self, name: str) -> bytes:
        info = self._members[name]
        label = self.label(name)
        if info.file_size > MAX_FILE_BYTES:
            raise DatasetError(label, f"refused: declares {info.file_size} bytes")
        if info.compress_size and info.file_size / info.compress_size > MAX_ZIP_RATIO and info.file_size > 1 << 20:
            raise DatasetError(label, "refused: compression ratio of a zip bomb")
        try:
            with self._zip.open(info) as fh:
                data = fh.read(info.file_size + 1)
        except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError, RuntimeError) as exc:
            raise DatasetError(label, f"cannot read zip member ({exc})") from None
        if len(data) > info.file_size:
            raise DatasetError(label, "refused: member inflates past its declared size")
        return data
