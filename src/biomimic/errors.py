"""Errors BioMimic raises for bad input, each naming what is wrong."""


class BioMimicError(Exception):
    """Base class: an error a user can act on, with a message that says how."""


class UnknownBodyError(BioMimicError, KeyError):
    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class MotionFormatError(BioMimicError, ValueError):
    """A motion file that cannot be used: missing array, bad shape, NaN, unknown joint..."""


class CheckpointError(BioMimicError, RuntimeError):
    """A run folder or checkpoint that cannot be loaded or resumed."""


class ConfigError(BioMimicError, ValueError):
    """A setting with no meaning: an unknown mode, recipe or preset, or a combination that cannot
    work (e.g. a symmetry loss on a body with no left and right)."""
