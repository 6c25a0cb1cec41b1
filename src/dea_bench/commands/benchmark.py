"""`dea-bench benchmark NAME [--json]`: run one of the benchmark scripts.

The scripts live in `dea_bench.benchmarks.<NAME>` (so an installed bench has them) and
are wrapped by the files in the repository's `benchmarks/` folder. Each module exposes
`main(json_output: bool, out_dir: pathlib.Path) -> int`.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from dea_bench.commands.paths import output_dir

BENCHMARKS = ("models", "vision", "runner", "fidelity")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("benchmark", help="print speed and error figures")
    parser.add_argument("name", choices=BENCHMARKS, help="which benchmark to run")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--out", type=output_dir("plot folder"), default=Path("."), help="folder for plots (default .)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    module = importlib.import_module(f"dea_bench.benchmarks.{args.name}")
    return int(module.main(json_output=args.json, out_dir=args.out))
