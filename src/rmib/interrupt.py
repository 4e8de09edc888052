"""Graceful stop on SIGINT / SIGTERM: the run loop finishes its current chunk of steps, writes a
checkpoint and its outputs, and returns with status "interrupted" (the CLI then exits with 130).

A second signal while stopping raises KeyboardInterrupt at once (the outputs already written stay valid:
every file is written atomically).
"""

from __future__ import annotations

import signal
import threading


class GracefulStop:
    """Context manager; `requested` turns true at the first SIGINT/SIGTERM (main thread only, elsewhere
    it does nothing and Ctrl-C raises KeyboardInterrupt as usual)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.requested = False
        self.signal_name: str | None = None
        self._saved: dict = {}

    def _handler(self, signum, frame):  # noqa: ARG002
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        self.signal_name = signal.Signals(signum).name

    def __enter__(self) -> "GracefulStop":
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._saved[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._saved.items():
            signal.signal(s, h)
        self._saved.clear()
