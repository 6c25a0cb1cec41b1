"""The models against the paper's measurements, nominal, with the water column and calibrated.

`python benchmarks/fidelity.py [--json] [--out DIR]` is `dea-bench benchmark fidelity [--json] [--out DIR]`
(the figures in dea_bench.benchmarks.fidelity): the same expected duration at the start, the same
temporary folder by default, JSON only on stdout with --json, the same exit codes (--help).
"""

from __future__ import annotations

import sys

from dea_bench.cli import main

if __name__ == "__main__":
    sys.exit(main(["benchmark", "fidelity", *sys.argv[1:]]))
