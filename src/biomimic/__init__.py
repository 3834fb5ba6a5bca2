"""BioMimic: physics-based motion imitation with muscle-driven humanoids in MuJoCo."""

__version__ = "0.1.0"

from biomimic.logs import install_mujoco_warning_handler as _install

_install()
