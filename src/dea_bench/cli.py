"""The `dea-bench` command: a thin dispatcher over the subcommand modules in `commands/`.

Each module in COMMANDS has `register(subparsers)`, which adds its parser and sets
`handler=function(args) -> int`. Errors that the user can fix exit 2 with one line.

Only the module of the command being run is imported: the others are listed with their
one-line help from COMMANDS, so `dea-bench --help` loads neither numpy nor scipy, and no
command pays for the imports of another (OpenCV, matplotlib, pydantic).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Mapping, MutableMapping, Sequence

from dea_bench import __version__
from dea_bench.core.errors import ConfigError, DeaBenchError, UsageError
from dea_bench.core.interrupts import Terminated

# command name: (module in dea_bench.commands, one-line help shown by `dea-bench --help`)
COMMANDS = {
    "predict": ("predict", "predict the dome for a pressure and voltage"),
    "fit-modulus": ("fit_modulus", "fit Young's modulus to uniaxial test data"),
    "measure": ("measure", "measure the dome's apex (and profile) in side-view images"),
    "calibrate-camera": ("calibrate_camera", "fit the camera's lens distortion to checkerboard frames"),
    "check": ("check", "validate a protocol and run the pre-flight safety check"),
    "run": ("run", "run a protocol (default: on the built-in simulated bench)"),
    "report": ("report", "plot a recorded run and summarise its errors"),
    "runs": ("runs", "list the recorded runs in a folder"),
    "lifetime": ("lifetime", "Weibull statistics of breakdown across runs"),
    "sim": ("sim", "the simulated bench"),
    "benchmark": ("benchmark", "print speed and error figures"),
}


EPILOG = """\
`dea-bench COMMAND --help` says what a command does, its units and its exit codes.
Every dimensional value is written with its unit (16mm, 0.8MPa, 1.37kPa, 3kV, 2s).

exit codes:
  0   done
  2   invalid input: one line naming the flag, or the file, field and value (nothing energized)
  3   a run aborted by a safety check, Ctrl-C or SIGTERM (the reason printed and recorded)
  1   failed (printed; a run that could not verify HV off says DANGER)
  130 Ctrl-C before anything started; 141 the reader of stdout went away (| head)
"""


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr and exit 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(argv: Sequence[str] | None = None) -> Parser:
    """Return the parser: the command named in `argv` registered in full, the others listed.

    `argv=None` registers every command in full (for tools that inspect the parser).
    """
    parser = Parser(
        prog="dea-bench",
        description="Bench controller for balloon-type dielectric elastomer actuators.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("--version", action="version", version=f"dea-bench {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="COMMAND")
    chosen = None if argv is None else next((word for word in argv if word in COMMANDS), "")
    for name, (module_name, help_text) in COMMANDS.items():
        if chosen is None or name == chosen:
            importlib.import_module(f"dea_bench.commands.{module_name}").register(subparsers)
        else:
            subparsers.add_parser(name, help=help_text)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run `dea-bench` with `argv`; return the exit code (130 for a Ctrl-C, 143 for a SIGTERM, before a run started)."""
    try:
        return _main(argv)
    except Terminated:  # SIGTERM before a run started (a claimed folder's run.json says so)
        print("dea-bench: terminated (SIGTERM) before the run started; nothing was energized", file=sys.stderr)
        return 143
    except KeyboardInterrupt:  # a started run handles its own Ctrl-C and returns its result
        print("dea-bench: interrupted (Ctrl-C); no run was in progress", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away (`| head`); a run's record is already finished
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the interpreter's final flush does not fail again
        return 141  # 128 + SIGPIPE, as a shell reports it


def one_blas_thread(environ: MutableMapping[str, str], modules: Mapping[str, object]) -> bool:
    """Ask OpenBLAS for one thread unless the user chose (OPENBLAS_NUM_THREADS); True when asked.

    The bench's linear algebra is on systems of 2-6 unknowns (a rim's ellipse, a foot's fit,
    an ODE state), too small for a thread pool to share, but numpy's OpenBLAS starts one per
    core and its idle threads spin: a frame measured from scratch cost twice its own CPU
    (0.26 s of process CPU for 0.14 s of work on this 2-core machine) and the import 0.4 s
    more. OpenBLAS reads the variable once, when numpy is first imported: too late after.
    """
    if "numpy" in modules or "OPENBLAS_NUM_THREADS" in environ:
        return False
    environ["OPENBLAS_NUM_THREADS"] = "1"
    return True


def _main(argv: Sequence[str] | None) -> int:
    one_blas_thread(os.environ, sys.modules)
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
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
