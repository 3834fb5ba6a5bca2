"""Reference motions: the Motion format, validation, resampling and bundled reference data."""

from biomimic.motion.motion import SCHEMA_VERSION, Motion

__all__ = ["SCHEMA_VERSION", "Motion"]
