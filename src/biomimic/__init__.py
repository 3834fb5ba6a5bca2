"""BioMimic: physics-based motion imitation with muscle-driven humanoids in MuJoCo."""

import os

# Offscreen rendering needs its GL backend chosen before MuJoCo is first imported; EGL works
# headless on the CPU (Mesa). A MUJOCO_GL set by the user wins.
os.environ.setdefault("MUJOCO_GL", "egl")

from biomimic.logs import install_mujoco_warning_handler as _install  # noqa: E402

__version__ = "0.1.0"

_install()
