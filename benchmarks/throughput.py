"""Throughput of raw MuJoCo vs the BioMimic environment vs training, ratios from one run.

Same as `biomimic bench` (which see for options); kept here so that benchmarks live together.
Results and the machine they were measured on: docs/performance.md.
"""

import sys

from biomimic.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
