"""The C3D parser's own process. `ezc3d` is a C++ library: on a damaged file it can crash the
process or loop for ever, so BioMimic runs it here, where that costs this process and never the
caller's job (`biomimic.motion.c3d` restarts it and reports the file).

Run as a script (it imports no BioMimic module): one request per stdin line, a JSON list
`[c3d_path, npz_path]`; one answer per stdout line, `ok` (the arrays are in npz_path) or
`error <message>`.
"""

import ctypes
import json
import os
import signal
import sys

import numpy as np


def _parameter(c, group, name):
    try:
        return c["parameters"][group][name]["value"]
    except KeyError:
        return None


def read(path: str, out: str) -> None:
    import ezc3d

    c = ezc3d.c3d(path)
    arrays = {
        "points": np.asarray(c["data"]["points"], dtype=np.float64),
        "labels": np.array([str(s) for s in (_parameter(c, "POINT", "LABELS") or [])], dtype=str),
        "header_rate": np.float64(c["header"]["points"]["frame_rate"]),
    }
    rate, units = _parameter(c, "POINT", "RATE"), _parameter(c, "POINT", "UNITS")
    if rate is not None:
        arrays["rate"] = np.asarray(rate, dtype=np.float64).ravel()
    if units is not None and len(units):
        arrays["units"] = np.array([str(u) for u in units], dtype=str)
    residuals = c["data"].get("meta_points", {}).get("residuals")
    if residuals is not None:
        arrays["residuals"] = np.asarray(residuals, dtype=np.float64)
    np.savez(out, **arrays)


def main() -> None:
    parent = int(sys.argv[1])
    try:  # die with the parent (Linux: PR_SET_PDEATHSIG), so a killed job leaves no parser
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:
        return
    for line in sys.stdin:
        try:
            path, out = json.loads(line)
            read(path, out)
            answer = "ok"
        except Exception as exc:  # anything ezc3d or numpy raise is the file's fault
            answer = "error " + " ".join(f"{type(exc).__name__}: {exc}".split())[:500]
        sys.stdout.write(answer + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
