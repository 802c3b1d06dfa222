"""What every atheris harness here shares: coverage of the modules under test, and libFuzzer's command line.

A harness defines ``one_input(data: bytes)`` (raise on anything but a clean result or the reader's
one-line error) and ``seeds()`` (small valid inputs made in code), then calls :func:`fuzz`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from types import ModuleType


def instrument(*modules: ModuleType) -> None:
    """Give atheris coverage of every function and method defined in ``modules``."""
    import atheris

    for module in modules:
        for obj in vars(module).values():
            if getattr(obj, "__module__", None) != module.__name__:
                continue
            members = vars(obj).values() if isinstance(obj, type) else (obj,)
            for member in members:
                member = member.fget if isinstance(member, property) else member
                if hasattr(member, "__code__"):
                    atheris.instrument_func(member)


def fuzz(one_input: Callable[[bytes], None], seeds: Callable[[], dict[str, bytes]], modules: tuple[ModuleType, ...],
         argv: list[str] | None = None, mutator: Callable[[bytes, int, int], bytes] | None = None) -> None:
    """Run libFuzzer on ``one_input`` (with ``mutator`` as its custom mutator when given); the seeds go
    into a temporary corpus when no folder or file is named."""
    import atheris

    argv = list(sys.argv if argv is None else argv)
    if not [a for a in argv[1:] if not a.startswith("-")]:
        corpus = Path(tempfile.mkdtemp(prefix="fuzz-corpus-"))
        for name, data in seeds().items():
            (corpus / name).write_bytes(data)
        argv.append(str(corpus))
    warnings.simplefilter("error")  # a numpy RuntimeWarning means an unchecked value: a crash
    instrument(*modules)
    if mutator is None:
        atheris.Setup(argv, one_input)
    else:
        atheris.Setup(argv, one_input, custom_mutator=mutator)
    atheris.Fuzz()


def replay(one_input: Callable[[bytes], None], data: bytes) -> None:
    """One input through a harness in this process, with warnings as errors, exactly as :func:`fuzz` runs it (a numpy
    RuntimeWarning there is a crash, so it must be one here too)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        one_input(data)


def bounded_run(harness: ModuleType, tmp_path: Path, runs: int = 2000) -> None:
    """Run ``harness`` (a module of this folder) as a script on its seeds for ``runs`` inputs; fail on any crash.

    The bounded run CI does for every reader; a longer one is the same script with other libFuzzer flags.
    """
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for name, data in harness.seeds().items():
        (corpus / name).write_bytes(data)
    # TMPDIR: whatever the harness writes to a temporary folder stays inside the test's own folder
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    run = subprocess.run([sys.executable, harness.__file__, f"-runs={runs}", "-seed=1", "-max_total_time=120", str(corpus)],
                         check=False, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert f"Done {runs} runs" in run.stderr, run.stderr[-3000:]
    assert not list(tmp_path.glob("crash-*")), "the run wrote a crash input"
