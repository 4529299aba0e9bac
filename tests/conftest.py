"""Shared test setup: off-screen rendering before mujoco is imported."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from plantlab import plants  # noqa: E402,F401  (imports mujoco after MUJOCO_GL is set)
