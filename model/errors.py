"""The project's own error types: every expected failure is one of these, with a one-line message."""

from __future__ import annotations


class LGrasp6DError(Exception):
    """Base class: a failure the user can act on (bad file, bad argument), not a bug."""


class DatasetError(LGrasp6DError):
    """A dataset path or file that cannot be used; the message names the file and the problem."""

    def __init__(self, file: str, reason: str) -> None:
        self.file = str(file)
        self.reason = reason
        super().__init__(f"{self.file}: {reason}")


class UnsafePickleError(DatasetError):
    """A pickle that asks for something other than plain data (a code-execution attempt or a foreign object)."""


class InputError(LGrasp6DError):
    """A bad argument or array handed to a public function (wrong shape, NaN, empty)."""


def first_line(exc: BaseException, limit: int = 160) -> str:
    """A third-party exception as one short line for our messages (torch's run over several)."""
    text = str(exc).strip()
    return (text.splitlines()[0][:limit] if text else type(exc).__name__)
