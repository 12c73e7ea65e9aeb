"""Load a script of the repository (a recipe, a benchmark, the ROS node) as a module, for tests."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def load_script(path: str, name: str | None = None):
    """The module of ``ROOT/path``, executed fresh (not put in ``sys.modules``)."""
    spec = importlib.util.spec_from_file_location(name or Path(path).stem + "_under_test", ROOT / path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
