"""Retargeting throughput (IK frames/s per core vs raw MuJoCo kinematics; dataset frames/s with
1 and 2 workers). Same as `biomimic bench-retarget`; results: docs/performance.md."""

import sys

from biomimic.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench-retarget", *sys.argv[1:]]))
