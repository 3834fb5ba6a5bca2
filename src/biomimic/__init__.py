"""BioMimic: physics-based motion imitation with muscle-driven humanoids in MuJoCo."""

__version__ = "0.1.0"
