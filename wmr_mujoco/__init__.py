"""wmr-mujoco: a MuJoCo testbed for trajectory tracking of nonholonomic wheeled mobile robots."""

from __future__ import annotations

import os

# dm_control picks an OpenGL backend at import; this package never renders by default, and
# on a machine without a display the GLFW probe only warns. Users who render set MUJOCO_GL.
os.environ.setdefault("MUJOCO_GL", "disable")

__version__ = "0.1.0"

from wmr_mujoco.params import DYNAMIC_MODELS, DynamicModel, RobotParams

__all__ = ["DYNAMIC_MODELS", "DynamicModel", "RobotParams", "__version__"]
