"""Route MuJoCo's C-level warnings into Python logging instead of raw stderr lines.

Unstable simulations are detected and counted by the simulator, so their warnings are logged
at debug level; MjSpec's note about attaching with an empty prefix (which the packaged models
trigger and which is harmless here) is dropped.
"""

from __future__ import annotations

import logging

import mujoco

log = logging.getLogger("biomimic.mujoco")


def _handler(message: str) -> None:
    if "empty prefix" in message:
        return
    log.debug("MuJoCo: %s", message.strip())


def install_mujoco_warning_handler() -> None:
    mujoco.set_mju_user_warning(_handler)
