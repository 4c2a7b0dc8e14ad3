"""Loaded by pytest before it collects anything, tests and doctests alike.

Collecting the doctests of ``recorders/`` imports MuJoCo, which chooses its OpenGL backend
when it is first imported: headless rendering needs ``MUJOCO_GL=egl`` set before that.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
