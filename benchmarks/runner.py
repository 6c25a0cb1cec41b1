"""Runner benchmark: a dry run's speed and the fault-to-HV-off latency.

`python benchmarks/runner.py [--json] [--out DIR]` is `dea-bench benchmark runner [--json] [--out DIR]`
(the figures in dea_bench.benchmarks.runner): the same expected duration at the start, the same
temporary folder by default, JSON only on stdout with --json, the same exit codes (--help).
"""

from __future__ import annotations

import sys

from dea_bench.cli import main

if __name__ == "__main__":
    sys.exit(main(["benchmark", "runner", *sys.argv[1:]]))
