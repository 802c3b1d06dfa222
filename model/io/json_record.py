"""Small JSON records the tools write beside a dataset (planted-error truth, a camera's base pose): read with errors
that name the file and say what was expected."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from model.errors import InputError

T = TypeVar("T")


def read_json(path: str | Path, what: str, hint: str | None = None) -> Any:
    """The JSON document at ``path``; an :class:`InputError` naming ``what`` when it is missing (``hint``: how to make
    one) or unreadable."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: no {what}" + (f" ({hint})" if hint else "")) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a readable {what} ({exc})") from None


def read_entries(path: str | Path, fmt: str, key: str, make: Callable[[dict], T], what: str,
                 hint: str | None = None) -> list[T]:
    """``make(entry)`` for each entry of the list ``key`` of a record whose ``"format"`` is ``fmt``."""
    doc = read_json(path, what, hint)
    if not isinstance(doc, dict) or doc.get("format") != fmt or not isinstance(doc.get(key), list):
        raise InputError(f"{path}: not a {fmt} record")
    try:
        return [make(e) for e in doc[key]]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: a malformed entry ({exc})") from None
