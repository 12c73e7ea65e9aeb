"""Shared set-up of the tests: headless MuJoCo rendering (EGL), as .ci/run has it.

Set before anything imports mujoco, so that ``python -m pytest`` alone runs the same tests as CI.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")


import csv  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture
def write_trials_csv(tmp_path):
    """``write_trials_csv(rows)`` -> the path of a trials.csv in ``tmp_path`` holding ``rows`` (dicts, one header)."""
    def write(rows, name="trials.csv"):
        path = tmp_path / name
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        return path
    return write
