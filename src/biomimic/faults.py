"""Named crash points, for tests that kill a process at an exact moment of its work.

With `BIOMIMIC_CRASH_AT=<point>` (or `<point>:<n>`) in the environment, the process kills itself
with SIGKILL the first (n-th) time it reaches `crash_point("<point>")`: what a power cut or an
OOM kill does there, without the timing luck of a kill sent from outside. Unset, a crash point
costs one dictionary lookup.
"""

from __future__ import annotations

import os
import signal

ENV = "BIOMIMIC_CRASH_AT"
_seen: dict[str, int] = {}


def crash_point(name: str) -> None:
    setting = os.environ.get(ENV)
    if not setting:
        return
    point, _, nth = setting.partition(":")
    if point != name:
        return
    _seen[name] = _seen.get(name, 0) + 1
    if _seen[name] >= int(nth or 1):
        os.kill(os.getpid(), signal.SIGKILL)
