"""One-line errors for every recipe: bad input, the file system and Ctrl-C end with one line, never a traceback.

``with one_line_errors("evaluate"):`` around a recipe's work turns

- the library's own errors (a bad config, checkpoint, map, recording, a failed training step) into
  ``error: <message>`` and exit status 2;
- an ``OSError`` (read-only file system, full disk, a name too long, not a directory, permission) into
  ``error: <what>: <path>`` and exit status 2;
- ``KeyboardInterrupt`` into ``<prog>: interrupted`` and exit status 130 (128 + SIGINT, the shell's rule).

With ``HYDRA_FULL_ERROR=1`` the first two raise with their traceback, for debugging. A ``SystemExit``
(a refused or finished command) passes at once; the library's error types (torch, the simulator) are
imported only for an exception that is not a builtin one.
"""

from __future__ import annotations

import contextlib
import os
import sys

from vertinav.errors import TrainingError, describe_os_error  # noqa: F401  (describe_os_error: imported from here)

INTERRUPTED = 130  # exit status of a process ended by SIGINT (128 + 2)


def library_errors() -> tuple[type[BaseException], ...]:
    """The exception types that mean bad input to the library (imported late: no package cycle)."""
    from vertinav.checks import ConfigError  # the base: training's ConfigError and the modules' own checks
    from vertinav.envs.maps import MapError
    from vertinav.policy import CheckpointError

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
    except SystemExit:
        raise  # a refused command or a finished one: nothing to print, nothing to import
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        sys.stderr.flush()
        sys.exit(INTERRUPTED)
    except Exception as err:
        if not _is_library_error(err, tuple(extra)):
            if not isinstance(err, OSError):
                raise
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            fail(describe_os_error(err))
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        fail(str(err) or type(err).__name__)


def _is_library_error(err: BaseException, extra: tuple[type[BaseException], ...]) -> bool:
    """Whether ``err`` is one of ``extra`` or of :func:`library_errors`; the library's types are imported
    (torch, the simulator) only for an exception that is not a builtin one, so an ``OSError`` or a bug's
    ``TypeError`` passes without the import."""
    if isinstance(err, extra):
        return True
    if type(err).__module__ == "builtins":
        return False
    return isinstance(err, library_errors())
