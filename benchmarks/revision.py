"""A git revision's code beside this checkout, for the benchmarks' ``--against REV``.

    with revision_tree("fbf9df7", "recipe_throughput") as tree:   # a temporary detached ``git worktree``
        ...  # run tree / "recipes" / "d3qn.py" with PYTHONPATH=tree

The tree is removed on leaving, also after an error; a revision git does not know is one line
naming the benchmark and the revision (``SystemExit``), not a traceback.
"""

from __future__ import annotations

import contextlib
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@contextlib.contextmanager
def revision_tree(rev: str, who: str) -> Iterator[Path]:
    """The code of ``rev`` in a temporary worktree of this repository, for the length of the ``with``."""
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / f"rev-{rev.replace('/', '_')}"
        made = subprocess.run(["git", "worktree", "add", "--detach", str(tree), rev], cwd=ROOT, capture_output=True,
                              text=True)
        if made.returncode != 0:
            raise SystemExit(f"{who}: --against {rev}: {made.stderr.strip()}")
        try:
            yield tree
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True)
            subprocess.run(["git", "worktree", "prune"], cwd=ROOT, capture_output=True)  # if removing failed
