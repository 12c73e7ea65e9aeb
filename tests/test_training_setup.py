"""A new user's first commands: ``import vertinav`` then ``gymnasium.make``; README's test command is CI's."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_import_vertinav_registers_the_gymnasium_id():
    code = ("import sys, gymnasium, vertinav\n"
            "assert 'vertinav/DroneNav-v0' in gymnasium.registry\n"
            "assert 'vertinav.envs' not in sys.modules  # registering imports nothing heavy\n"
            "env = gymnasium.make('vertinav/DroneNav-v0', cfg={'camera': {'height': 12, 'width': 16}})\n"
            "obs, info = env.reset(seed=0)\n"
            "print(obs.shape)\n"
            "import vertinav.envs  # registers the same id again, quietly\n")
    out = subprocess.run([sys.executable, "-W", "error::UserWarning:gymnasium", "-c", code], capture_output=True,
                         text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(12, 16)"


def test_the_readme_test_command_runs_what_ci_runs():
    """README says ``python -m pytest``; conftest.py sets MUJOCO_GL=egl, so the GL test runs without .ci/run."""
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert "&& python -m pytest\n" in readme and "\npython -m pytest -q\n" in ci
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
                          "tests/test_sensors.py::test_rgb_render_from_the_drone_camera"],
                         capture_output=True, text=True, timeout=180, cwd=ROOT, env=env)
    assert out.returncode == 0 and "1 passed" in out.stdout and "skipped" not in out.stdout, out.stdout
