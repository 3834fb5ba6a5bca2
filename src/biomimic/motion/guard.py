"""One rule for every motion-file loader: a bad file raises `MotionFormatError` naming it.

The loaders check what they know to check and name the field; this guard catches what slips
past them (an array of strings where numbers belong, a truncated zip member), so a caller such
as a dataset job sees one kind of error for a bad file, whatever the file does.
"""

from __future__ import annotations

import functools
import zipfile

from biomimic.errors import MotionFormatError

_FILE_FAULTS = (
    ValueError, TypeError, IndexError, KeyError, AttributeError, OverflowError, RecursionError,
    UnicodeError, EOFError, zipfile.BadZipFile, MemoryError,
)  # fmt: skip


def guarded_loader(func):
    """Wrap a loader whose first argument is the file's path."""

    @functools.wraps(func)
    def load(path, *args, **kwargs):
        try:
            return func(path, *args, **kwargs)
        except MotionFormatError:
            raise
        except _FILE_FAULTS as exc:
            reason = " ".join(str(exc).split())[:300] or "no detail"
            raise MotionFormatError(f"{path}: malformed file ({type(exc).__name__}: {reason})") from exc

    return load
