"""The errors every layer shares, imported by the command line and the training code alike.

:class:`TrainingError` (training cannot go on) and :func:`describe_os_error` (an ``OSError`` in a
few words) live here so that :mod:`vertinav.cli` and :mod:`vertinav.training.checkpoint` need not
import each other; both re-export them under their old names.
"""

from __future__ import annotations

import errno
import os


class TrainingError(RuntimeError):
    """Training cannot go on (non-finite loss or weights, a failed checkpoint write, a folder in use);
    nothing was written after the last checkpoint."""


def describe_os_error(err: OSError) -> str:
    """``<what went wrong>: <path>``, e.g. ``no space left on device: runs/x/checkpoint.pt``."""
    what = err.strerror or (errno.errorcode.get(err.errno, "") if err.errno else "") or str(err) or type(err).__name__
    what = what[:1].lower() + what[1:]
    paths = [p for p in (err.filename, err.filename2) if p is not None]
    return f"{what}: {' -> '.join(os.fsdecode(p) for p in paths)}" if paths else what
