"""`dea-bench check PROTOCOL [--bench FILE]`: validate, pre-flight, print the steps.

Exit 0 when the protocol may run on the bench, 2 when it is invalid or refused (every
problem listed, not only the first). A pre-flight that will take more than a few seconds
(model "neo-hookean-full": about a minute for the default sweep) says so on stderr before
it starts and shows each step as it is solved; what stdout prints is the same either way.
"""

from __future__ import annotations

import argparse
import sys

from dea_bench.commands.about import about
from dea_bench.commands.paths import existing_file
from dea_bench.protocols.registry import kind_of_protocol
from dea_bench.run.live import make_check_progress
from dea_bench.session import check_protocol


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "check", help="validate a protocol and run the pre-flight safety check", **about("check")
    )
    parser.add_argument("protocol", type=existing_file("protocol file", (".toml",)), help="protocol file (TOML)")
    parser.add_argument(
        "--bench",
        type=existing_file("bench file", (".toml",)),
        default=None,
        help="bench file (default: the built-in simulated bench)",
    )
    parser.set_defaults(handler=_check)


def print_refused(problems: list[str], lead: str = "\nREFUSED: ") -> None:
    """Print `lead`, the problem count and each pre-flight problem on stderr."""
    print(f"{lead}{len(problems)} problem(s):", file=sys.stderr)
    for problem in problems:
        print(f"  {problem}", file=sys.stderr)


def _check(args: argparse.Namespace) -> int:
    # A slow pre-flight (the full solve: a minute) says so and shows each step on stderr; stdout unchanged.
    report = check_protocol(args.protocol, args.bench, progress=make_check_progress(sys.stderr))
    lines, ok_line = kind_of_protocol(report.protocol).plan(report)
    for line in lines:
        print(line)
    for note in report.notes:
        print(note)
    if report.problems:
        print_refused(report.problems)
        return 2
    print(f"\n{ok_line}")
    return 0
