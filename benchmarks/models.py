"""Speed against error of every balloon model.

`python benchmarks/models.py [--json] [--out DIR]` is `dea-bench benchmark models [--json] [--out DIR]`
(the figures in dea_bench.benchmarks.models): the same expected duration at the start, the same
temporary folder by default, JSON only on stdout with --json, the same exit codes (--help).
"""

from __future__ import annotations

import sys

from dea_bench.cli import main

if __name__ == "__main__":
    sys.exit(main(["benchmark", "models", *sys.argv[1:]]))
