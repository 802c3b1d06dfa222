"""Ctrl+C and ``kill -INT`` for the long-running front ends (the viewer, ``serve``, every command).

A process that a non-interactive shell starts in the background (``lgrasp6d serve scenes/ &`` in a
script) inherits SIGINT as *ignored*, and Python keeps an ignored signal ignored, so ``kill -INT``
did nothing. :func:`restore_interrupt` gives SIGINT back its usual meaning, KeyboardInterrupt in the
main thread, which the front ends turn into a clean stop. SIGTERM keeps its default (the process
ends at once).
"""

from __future__ import annotations

import signal
import threading


def restore_interrupt() -> bool:
    """SIGINT raises KeyboardInterrupt again if it was ignored; whether it was (False off the main thread too)."""
    if threading.current_thread() is not threading.main_thread() or signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        return False
    signal.signal(signal.SIGINT, signal.default_int_handler)
    return True
