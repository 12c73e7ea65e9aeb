"""Shared set-up of the tests: headless MuJoCo rendering (EGL), as .ci/run has it.

Set before anything imports mujoco, so that ``python -m pytest`` alone runs the same tests as CI.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
