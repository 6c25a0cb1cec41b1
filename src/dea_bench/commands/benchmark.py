"""`dea-bench benchmark NAME [--json] [--out DIR]`: run one of the benchmark scripts.

The scripts live in `dea_bench.benchmarks.<NAME>` (so an installed bench has them) and
are wrapped by the files in the repository's `benchmarks/` folder, which call this
command. Each module exposes `main(json_output: bool, out_dir: pathlib.Path) -> int`.

Every benchmark behaves the same here: it says at the start, on stderr, how long it
takes and where its files go; its files go to `--out` or else a new temporary folder
(never the current one); with `--json` stdout is the JSON document alone (any other
line the module prints goes to stderr); and exit 0 means the figures were measured,
each target reported met or not.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import sys
import tempfile
from pathlib import Path

from dea_bench.commands.paths import output_dir
from dea_bench.core.errors import DeaBenchError

BENCHMARKS = ("models", "vision", "runner", "fidelity", "uncertainty")

# Wall time of a whole benchmark on the project's 2-core machine (measured; printed at the start).
EXPECTED_S = {"models": 313, "vision": 347, "runner": 25, "fidelity": 195, "uncertainty": 60}

# What each benchmark writes into its folder (the others write nothing).
WRITES = {"models": "the speed/error plot"}

EPILOG = """\
what each measures:
  models    seconds per evaluation against the error of every balloon model, against the
            full neo-Hookean solve; start-up time of `dea-bench predict` (about 5 min)
  vision    frames per second on one core and the apex error in pixels against exact
            truth, on generated photographs and the simulated camera (about 6 min)
  runner    a dry run's wall time against the bench time it represents, per-step cost,
            and fault-to-HV-off latency in each phase of a run (about 25 s)
  fidelity  the models against the paper's measured apex, in mm and %, nominal, with
            the water column and calibrated at 0 kV (about 3 min)
  uncertainty  chi2/dof of a dry run's measured apex against the simulator's truth with
            its recorded uncertainty, per condition (default, camera noise, blur, a
            jittering head), with the median sigma, the rms error and the wall time
            per run (about 1 min)

Figures are SI or say their unit (s, ms, px, mm, %, kV). The expected duration and
where files go are printed to stderr at the start. Files (the models plot) go to --out,
else to a new temporary folder, never the current one.

--json: stdout is the JSON document only; every other line goes to stderr.

exit codes:
  0  the figures were measured; each target is reported, met or not (a missed target
     is a figure, not a failure: the same for every benchmark)
  1  the benchmark could not measure (an error, printed)
  2  invalid arguments
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "benchmark",
        help="print speed and error figures",
        description="Run one benchmark and print its figures: speed and error side by side, with their targets.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("name", choices=BENCHMARKS, help="which benchmark to run")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table (JSON only on stdout)")
    parser.add_argument(
        "--out",
        type=output_dir("output folder"),
        default=None,
        help="folder for the benchmark's files (default: a new temporary folder, printed)",
    )
    parser.set_defaults(handler=_run)


def _minutes(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min"


def _run(args: argparse.Namespace) -> int:
    name = args.name
    temporary = args.out is None
    out = Path(tempfile.mkdtemp(prefix=f"dea-bench-benchmark-{name}-")) if temporary else args.out
    print(
        f"dea-bench benchmark {name}: expect about {_minutes(EXPECTED_S[name])} on 2 cores; "
        f"{WRITES.get(name, 'files, if any,')} into {out}",
        file=sys.stderr,
        flush=True,
    )
    try:
        return _measure(name, args.json, out)
    finally:
        if temporary and out.is_dir() and not any(out.iterdir()):
            out.rmdir()  # a benchmark that wrote nothing leaves no empty folder behind


def _measure(name: str, json_output: bool, out: Path) -> int:
    module = importlib.import_module(f"dea_bench.benchmarks.{name}")
    if not json_output:
        code = int(module.main(json_output=False, out_dir=out))
    else:
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            code = int(module.main(json_output=True, out_dir=out))
        document, others = split_json(printed.getvalue())
        for line in others:
            print(line, file=sys.stderr)
        print(document)
    return 0 if code == 0 else 1


def split_json(text: str) -> tuple[str, list[str]]:
    """Return the first JSON document in `text` and the other non-empty lines around it.

    A benchmark module prints its JSON and may print lines before or after it (a target
    missed, a note): those are messages, for stderr.
    """
    lines = text.splitlines(keepends=True)
    decoder = json.JSONDecoder()
    for index, line in enumerate(lines):
        if not line.lstrip().startswith(("{", "[")):
            continue
        rest = "".join(lines[index:])
        start = len(rest) - len(rest.lstrip())
        try:
            _, end = decoder.raw_decode(rest, start)
        except json.JSONDecodeError:
            continue
        before = [ln.rstrip("\n") for ln in lines[:index]]
        after = rest[end:].splitlines()
        return rest[start:end], [ln for ln in before + after if ln.strip()]
    raise DeaBenchError("the benchmark printed no JSON")
