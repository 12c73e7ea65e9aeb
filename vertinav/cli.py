"""One-line errors for every recipe: bad input, the file system and Ctrl-C end with one line, never a traceback.

``with one_line_errors("evaluate"):`` around a recipe's work turns

- the library's own errors (a bad config, checkpoint, map, recording, a failed training step) into
  ``error: <message>`` and exit status 2;
- an ``OSError`` (read-only file system, full disk, a name too long, not a directory, permission) into
  ``error: <what>: <path>`` and exit status 2;
- ``KeyboardInterrupt`` into ``<prog>: interrupted`` and exit status 130 (128 + SIGINT, the shell's rule).

With ``HYDRA_FULL_ERROR=1`` the first two raise with their traceback, for debugging.
"""

from __future__ import annotations

import contextlib
import os
import sys

from vertinav.errors import TrainingError, describe_os_error  # noqa: F401  (describe_os_error: imported from here)

INTERRUPTED = 130  # exit status of a process ended by SIGINT (128 + 2)


def library_errors() -> tuple[type[BaseException], ...]:
    """The exception types that mean bad input to the library (imported late: no package cycle)."""
    from vertinav.envs.maps import MapError
    from vertinav.policy import CheckpointError
    from vertinav.training.config import ConfigError

    return ConfigError, CheckpointError, TrainingError, MapError


def fail(text: str, status: int = 2):
    """Write ``error: <line>`` for each line of ``text`` to stderr and exit with ``status``."""
    lines = str(text).strip().splitlines() or ["unknown error"]
    sys.stderr.write("".join(f"error: {ln}\n" for ln in lines))
    sys.stderr.flush()
    sys.exit(status)


@contextlib.contextmanager
def one_line_errors(prog: str = "vertinav", extra: tuple[type[BaseException], ...] = ()):
    """Run the body; end the process with one line and a non-zero status on bad input, OSError or Ctrl-C."""
    try:
        yield
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        sys.stderr.flush()
        sys.exit(INTERRUPTED)
    except (library_errors() + tuple(extra)) as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        fail(str(err) or type(err).__name__)
    except OSError as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        fail(describe_os_error(err))
