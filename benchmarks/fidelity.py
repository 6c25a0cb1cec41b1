"""The models against the paper's measurements, nominal, with the water column and calibrated
(wraps dea_bench.benchmarks.fidelity)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dea_bench.benchmarks.fidelity import main

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--out", type=Path, default=Path("."), help="unused (no plot); kept like the others")
    args = parser.parse_args()
    sys.exit(main(json_output=args.json, out_dir=args.out))
