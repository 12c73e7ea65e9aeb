"""Ctrl-C and SIGTERM in a training run: the first asks the loop to checkpoint and stop, the second quits.

While the loop runs (``armed``), the first SIGINT or SIGTERM only sets :attr:`StopRequest.requested`;
the loop finishes its batch, writes an atomic checkpoint and returns normally (exit 0). A second
signal exits at once with status 130, without a traceback: the checkpoint on disk is the previous
one (atomic writes never leave half a file; a temp file is removed at the next start). Before the
loop is armed there is nothing to save, and the first signal exits at once.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

import tqdm


class StopRequest:
    def __init__(self, signals=(signal.SIGINT, signal.SIGTERM)):
        self.signals = signals
        self.requested: str | None = None  # the name of the signal that asked to stop
        self.armed = False
        self._previous = {}

    def __enter__(self) -> StopRequest:
        if threading.current_thread() is threading.main_thread():
            for sig in self.signals:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc):
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum, frame):
        name = signal.Signals(signum).name
        if not self.armed:
            sys.stderr.write(f"\n{name}: stopped before training started; nothing to save\n")
            sys.stderr.flush()
            os._exit(130)
        if self.requested:
            sys.stderr.write(f"\n{name} again: exiting now without saving (the last checkpoint stays)\n")
            sys.stderr.flush()
            os._exit(130)
        self.requested = name
        tqdm.tqdm.write(f"{name}: writing a checkpoint after this batch, then stopping ({name} again: quit now)",
                        file=sys.stderr)
