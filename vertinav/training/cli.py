"""The training recipe's command line: checks before Hydra runs, one-line errors, the resume hint.

``check_command_line`` runs before ``@hydra.main``: an unknown ``--config-name`` lists the recipes,
a mistyped key gets "did you mean", a value of the wrong type names the key and its type, a renamed
key (``env.env``, now ``env.sim``) its new name, on the command line and in the recipe's yaml files.
``one_line_errors`` (:mod:`vertinav.cli`) wraps the task: the library's own errors (bad config,
checkpoint, map, a non-finite loss) and the file system's end the process with one line on stderr
and exit status 2, Ctrl-C with status 130; with ``HYDRA_FULL_ERROR=1`` errors raise with their traceback.
"""

from __future__ import annotations

import os
import shlex
import sys

from vertinav.cli import fail, one_line_errors  # noqa: F401  (one_line_errors: the recipe's wrapper)
from vertinav.training.config import ConfigError, check_config_name, check_overrides, check_recipe_keys

_NO_CHECK_FLAGS = ("--hydra-help", "--version", "--shell-completion", "-sc", "--info", "-i")


def check_command_line(argv: list[str]) -> None:
    """The recipe name and the overrides on ``argv`` (``sys.argv[1:]``), against the schema."""
    if any(a in _NO_CHECK_FLAGS or a.startswith(("--info=", "--shell-completion=")) for a in argv):
        return
    from hydra._internal.utils import get_args_parser

    try:
        args, _ = get_args_parser().parse_known_args(argv)
    except SystemExit:  # argparse already printed the usage error
        raise
    try:
        dirs = [args.config_dir] if args.config_dir else []
        check_config_name(args.config_name, dirs)
        check_recipe_keys(args.config_name, dirs)  # a renamed key in the recipe's yaml files: its new name
        check_overrides(list(args.overrides or []))
    except ConfigError as err:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        fail(str(err))


def resume_command() -> str:
    """The command that continues this run: the same recipe and overrides, minus a start-over request."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return "the same command again"
    hc = HydraConfig.get()
    script = sys.argv[0] if sys.argv and sys.argv[0].endswith(".py") else "recipes/d3qn.py"
    args = ["python", os.path.relpath(script)]
    for src in hc.runtime.config_sources:
        if src.provider == "command-line" and src.schema == "file":
            args += ["--config-dir", os.path.relpath(str(src.path))]
    if hc.job.config_name != "d3qn":
        args += ["--config-name", hc.job.config_name]
    args += [o for o in hc.overrides.task
             if not o.lstrip("+~").startswith(("checkpoint.resume=", "checkpoint.overwrite="))]
    return " ".join(shlex.quote(a) for a in args)
