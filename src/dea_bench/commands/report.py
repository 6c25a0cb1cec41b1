"""`dea-bench report RUN_DIR`: plots (PNG) and a text summary of a recorded run."""

from __future__ import annotations

import argparse
from pathlib import Path

from dea_bench.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("report", help="plot a recorded run and summarise its errors")
    parser.add_argument("run_dir", type=Path, help="a run folder (with run.json and steps.csv)")
    parser.add_argument("--profiles", type=int, default=3, help="how many steps to draw profiles for (default 3)")
    parser.set_defaults(handler=_report)


def _report(args: argparse.Namespace) -> int:
    from dea_bench.report import make_report

    if not (args.run_dir / "run.json").is_file():
        raise UsageError(f"RUN_DIR {str(args.run_dir)!r} has no run.json: not a run folder")
    if not (1 <= args.profiles <= 20):
        raise UsageError(f"--profiles {args.profiles} must be between 1 and 20")
    from dea_bench.uniaxial.report import is_uniaxial_run, make_uniaxial_report

    if is_uniaxial_run(args.run_dir):  # the uniaxial study's own plot (Fig. 2)
        report = make_uniaxial_report(args.run_dir)
    else:
        report = make_report(args.run_dir, profile_steps=args.profiles)
    print(report.summary)
    from dea_bench.identity import describe_instruments
    from dea_bench.record import read_run

    for line in describe_instruments(read_run(args.run_dir)):  # what the run talked to
        print(line)
    for path in report.plots:
        print(f"plot: {path}")
    return 0
