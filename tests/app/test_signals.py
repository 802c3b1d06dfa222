"""A viewer or ``serve`` that a script starts in the background stops on ``kill -INT`` (issue 29).

A non-interactive shell starts ``cmd &`` with SIGINT ignored; the test starts both front ends
exactly that way, through ``bash -c '... & echo $!; wait'``, waits until each serves, sends SIGINT
to the PID the shell printed and expects a clean exit (status 0) within 5 s.
"""

from __future__ import annotations

import os
import select
import shlex
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from app.signals import restore_interrupt

REPO = Path(__file__).resolve().parents[2]
STOP_WITHIN_S = 5.0


def _listening(port: int) -> bool:
    """Whether an HTTP GET of / is answered (a bare TCP connect makes viser's websocket server log a traceback)."""
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2):
            return True
    except urllib.error.HTTPError:
        return True
    except OSError:
        return False


class Backgrounded:
    """``argv`` started by bash as a script starts it (``&``, no job control); the PID is the front end's own."""

    def __init__(self, argv: list[str]) -> None:
        script = f"{shlex.join(argv)} & echo PID $!; wait $!; echo EXIT $?"
        self.shell = subprocess.Popen(["bash", "-c", script], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      text=True, bufsize=1)
        self.lines: list[str] = []
        first = self.shell.stdout.readline()
        assert first.startswith("PID "), first
        self.pid = int(first.split()[1])

    def read_for(self, seconds: float) -> None:
        """Collect output for up to ``seconds`` (non-blocking beyond that)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.shell.stdout], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                return
            line = self.shell.stdout.readline()
            if not line:
                return
            self.lines.append(line.rstrip("\n"))

    def stop(self) -> None:
        if self.shell.poll() is None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.shell.wait(10)


def test_a_script_starts_background_jobs_with_sigint_ignored():
    """The premise: without the product's restore, such a process could not be interrupted."""
    probe = f"{shlex.quote(sys.executable)} -c 'import signal; print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN)' & wait"
    assert subprocess.run(["bash", "-c", probe], capture_output=True, text=True, timeout=60).stdout.strip() == "True"


def _serve_until_listening(proc: Backgrounded, port: int, timeout: float = 240.0) -> None:
    deadline = time.monotonic() + timeout
    while not _listening(port):
        assert proc.shell.poll() is None, "exited before serving:\n" + "\n".join(proc.lines)
        assert time.monotonic() < deadline, "not serving after 240 s:\n" + "\n".join(proc.lines)
        proc.read_for(0.5)


@pytest.mark.parametrize("front_end", ["viewer", "serve"])
def test_a_backgrounded_front_end_stops_on_kill_int(front_end, free_port):
    port = free_port
    if front_end == "viewer":
        argv = [sys.executable, "-m", "app.viewer.main", "scenes", "--port", str(port), "--no-api"]
    else:
        argv = [sys.executable, "-m", "app.cli", "serve", "scenes", "--port", str(port)]
    proc = Backgrounded(argv)
    try:
        _serve_until_listening(proc, port)
        sent = time.monotonic()
        os.kill(proc.pid, signal.SIGINT)
        while proc.shell.poll() is None and time.monotonic() - sent < STOP_WITHIN_S + 1:
            proc.read_for(0.2)
        took = time.monotonic() - sent
        proc.read_for(0.5)
        assert proc.shell.poll() is not None and took <= STOP_WITHIN_S, \
            f"{front_end} still running {took:.1f} s after kill -INT:\n" + "\n".join(proc.lines)
        assert "EXIT 0" in proc.lines, "\n".join(proc.lines)
        assert not _listening(port)
        assert not any("Traceback" in line for line in proc.lines), "\n".join(proc.lines)
    finally:
        proc.stop()


def test_restore_interrupt_only_undoes_an_ignored_sigint():
    before = signal.getsignal(signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        assert restore_interrupt() is True and signal.getsignal(signal.SIGINT) is signal.default_int_handler

        def own(signum, frame):  # a handler someone installed on purpose stays
            pass

        signal.signal(signal.SIGINT, own)
        assert restore_interrupt() is False and signal.getsignal(signal.SIGINT) is own
    finally:
        signal.signal(signal.SIGINT, before)
