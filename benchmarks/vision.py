"""Vision benchmark: speed on one core and apex error against exact truth.

`python benchmarks/vision.py [--json] [--out DIR]` is `dea-bench benchmark vision [--json] [--out DIR]`
(the figures in dea_bench.benchmarks.vision): the same expected duration at the start, the same
temporary folder by default, JSON only on stdout with --json, the same exit codes (--help).
"""

from __future__ import annotations

import sys

from dea_bench.cli import main

if __name__ == "__main__":
    sys.exit(main(["benchmark", "vision", *sys.argv[1:]]))
