"""The two-node Ray cluster cases (``tests/ray_cluster_cases.py``) in a pytest process of their own.

Joining the cases' token-authenticated cluster leaves Ray's process-wide authentication state behind (the
token the driver loaded), and a later local ``ray.init`` in the same process then fails with
``InvalidAuthToken`` (``tests/test_ray_collectors.py`` did, after these cases, in one pytest run). A process of
their own keeps every other test's Ray clean; the cases' own output comes back on failure.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "tests" / "ray_cluster_cases.py"


def test_the_two_node_cluster_cases_pass_in_a_process_of_their_own():
    pytest.importorskip("ray", reason="Ray is not installed: pip install -e '.[ray]' (CI installs it)")
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rs", str(CASES)],
                         cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"}, capture_output=True, text=True,
                         timeout=1500)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-8000:]
    last = out.strip().splitlines()[-1]
    assert " passed" in last and "skipped" not in last and "failed" not in last, out[-4000:]
    print(f"\nmeasured: {last}")
