"""The apex's error bars against its errors: chi2/dof per condition of the simulated bench.

`python benchmarks/uncertainty.py [--json] [--out DIR]` is `dea-bench benchmark uncertainty [--json] [--out DIR]`
(the figures in dea_bench.benchmarks.uncertainty): the same expected duration at the start, the same
temporary folder by default, JSON only on stdout with --json, the same exit codes (--help).
"""

from __future__ import annotations

import sys

from dea_bench.cli import main

if __name__ == "__main__":
    sys.exit(main(["benchmark", "uncertainty", *sys.argv[1:]]))
