"""One writer per folder: an OS file lock on ``FOLDER/<name>.lock``, held while a run or a sweep writes there.

:class:`FolderLock` takes ``fcntl.flock(LOCK_EX | LOCK_NB)`` on the lock file and writes the holder's
pid and role into it. The kernel drops the lock when the holder closes the file or ends in any way
(exit, exception, ``kill -9``, a crash), so a lock is never left behind by a dead process and needs no
clean-up; the file itself stays. A second writer is refused at once with :class:`FolderBusy`, whose
one-line message names the folder and the holder's pid. The lock file is opened ``O_CLOEXEC``: a
program the holder starts (``exec``) does not inherit it.

``recipes/d3qn.py`` locks its ``run_dir`` (``train.lock``) for the whole run, ``recipes/sweep.py``
its ``sweep_dir`` (``sweep.lock``) while the sweep trains, evaluates and writes its table.
"""

from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path

from vertinav.errors import TrainingError
from vertinav.training.config import ConfigError


class FolderBusy(TrainingError):
    """Another process holds the folder's lock: it trains or sweeps into that folder now."""


class FolderLock:
    """``with FolderLock(folder, "train"):`` holds ``folder/train.lock`` (the folder is made if missing)."""

    def __init__(self, folder, role: str, what: str = "folder"):
        self.folder = Path(folder)
        self.role = role
        self.what = what  # how the refusal names the folder: "run_dir", "sweep_dir"
        self.path = self.folder / f"{role}.lock"
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def holder(self) -> str:
        """The pid and role written by the process that holds the lock ('' when unreadable)."""
        try:
            return self.path.read_text(errors="replace").strip()[:200]
        except OSError:
            return ""

    def acquire(self) -> "FolderLock":
        if self._fd is not None:
            return self
        if self.folder.exists() and not self.folder.is_dir():
            raise ConfigError(f"{self.what}={self.folder}: not a folder (a file of that name is in the way)")
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise
            words = self.holder().split()
            pid = words[0] if words and words[0].isdigit() else None
            who = f"pid {pid}" if pid else "another process (its pid is not written yet)"
            role = f" ({' '.join(words[1:])})" if len(words) > 1 else ""
            raise FolderBusy(f"{self.what}={self.folder} is in use: {who}{role} holds {self.path}; "
                             "wait for it to end, or give this one another folder") from None
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()} {self.role}\n".encode())
        except OSError:
            os.close(fd)
            raise
        self._fd = fd
        return self

    def release(self):
        if self._fd is not None:
            fd, self._fd = self._fd, None
            try:
                fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                os.close(fd)

    def __enter__(self) -> "FolderLock":
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False
