"""Shared set-up of the tests: headless MuJoCo rendering (EGL), as .ci/run has it.

Set before anything imports mujoco, so that ``python -m pytest`` alone runs the same tests as CI.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")


import pytest  # noqa: E402


@pytest.fixture
def write_trials_csv(tmp_path):
    """``write_trials_csv(rows)`` -> the path of a trials.csv in ``tmp_path`` holding ``rows`` (dicts, one header)."""
    from vertinav.eval.seed_table import write_trials

    def write(rows, name="trials.csv"):
        path = tmp_path / name
        write_trials(path, rows)
        return path
    return write
