"""Bundled reference motions shipped inside the package."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from biomimic.errors import MotionFormatError
from biomimic.motion.motion import Motion

BUNDLED = {"legs22": "legs22_walk.npz", "myolegs": "myolegs_walk.npz", "myofullbody": "myofullbody_walk.npz"}


def bundled_motion_path(body: str) -> Path:
    if body not in BUNDLED:
        raise MotionFormatError(f"no bundled motion for body {body!r}; bundled: {', '.join(BUNDLED)}")
    return Path(str(files("biomimic.motion.data") / BUNDLED[body]))


def load_motion(source: str, body: str) -> Motion:
    """`source` is a path to a .npz motion, or 'walk' for the bundled level walk of `body`."""
    path = bundled_motion_path(body) if source == "walk" else Path(source)
    return Motion.load(path)
