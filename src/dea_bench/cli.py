"""The `dea-bench` command: a thin dispatcher over the subcommand modules in `commands/`.

Each module in COMMANDS has `register(subparsers)`, which adds its parser and sets
`handler=function(args) -> int`. Errors that the user can fix exit 2 with one line.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from dea_bench.errors import ConfigError, DeaBenchError, UsageError

COMMANDS = (
    "predict",
    "fit_modulus",
    "measure",
    "check",
    "run",
    "report",
    "sim",
    "benchmark",
)


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr and exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> Parser:
    """Return the parser with every available subcommand registered."""
    parser = Parser(prog="dea-bench", description="Bench controller for balloon-type dielectric elastomer actuators.")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"dea_bench.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"dea_bench.commands.{name}":
                raise  # a real missing dependency inside the module must not be hidden
            continue
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run `dea-bench` with `argv`; return the exit code (130 for a Ctrl-C before a run started)."""
    try:
        return _main(argv)
    except KeyboardInterrupt:  # a started run handles its own Ctrl-C and returns its result
        print("dea-bench: interrupted (Ctrl-C); no run was in progress", file=sys.stderr)
        return 130


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        return int(args.handler(args))
    except (UsageError, ConfigError) as exc:
        print(f"dea-bench {args.command}: error: {exc}", file=sys.stderr)
        return 2

    except DeaBenchError as exc:
        print(f"dea-bench {args.command}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
