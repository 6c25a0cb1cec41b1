"""`dea-bench runs [FOLDER] [--json]`: the runs in a folder, with how each ended.

One line per run folder (a subfolder with a run.json), oldest first: the folder, how it
ended ("did not finish (killed or crashed)" for a run whose record still says running),
the protocol, the steps recorded of those planned, the largest apex error, and whether
the bench was simulated. A damaged run folder is one line on stderr: left out when its
record cannot be read (run.json missing beside a steps.csv, a folder, not JSON, a field of
the wrong type, steps.csv a folder, ...), listed from what is left when it can (a torn
row, an unreadable event line, missing frames). Exit 0, damaged folders or not; 2 when
FOLDER is not a folder. With no FOLDER, the folder runs/ here; where there is none, "no
runs here" and exit 0.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dea_bench.commands.about import about
from dea_bench.commands.paths import existing_dir
from dea_bench.core.errors import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("runs", help="list the recorded runs in a folder", **about("runs"))
    parser.add_argument(
        "folder",
        nargs="?",
        type=existing_dir("runs folder"),
        default=None,
        help="a folder of run folders, or one run folder (default: runs, here)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object per run, one a line")
    parser.set_defaults(handler=_runs)


def _runs(args: argparse.Namespace) -> int:
    from dea_bench.protocols.balloon.rundata import list_runs

    if args.folder is None:  # argparse does not check a default: a missing runs/ here is no error
        args.folder = Path("runs")
        if args.folder.exists() and not args.folder.is_dir():
            raise UsageError(f"'runs' here ({Path.cwd()}) is a file, not a folder of runs")
        if not args.folder.is_dir():
            print(f"no runs here (no folder runs/ in {Path.cwd()})")
            return 0
    runs, problems = list_runs(args.folder)
    for problem in problems:  # stderr: stdout stays the table (or one JSON object a line) of what could be read
        print(f"dea-bench runs: not listed: {problem}", file=sys.stderr)
    for run in runs:
        if run.damage:
            print(f"dea-bench runs: {run.folder}: {'; '.join(run.damage)} (listed from what is left)", file=sys.stderr)
    if args.json:
        for run in runs:
            print(json.dumps(run.to_json()))
        return 0
    if not runs:
        print(f"no runs in {args.folder}")
        return 0
    rows = [
        (
            run.folder.name,
            run.run_id[:8] or "-",
            run.start_time[:16].replace("T", " "),
            run.status,
            run.protocol,
            f"{run.steps_recorded}/{run.steps_planned if run.steps_planned is not None else '?'}",
            "-" if run.max_abs_error_m is None else f"{run.max_abs_error_m * 1e3:.3f} mm",
            "simulated" if run.simulated else "real",
        )
        for run in runs
    ]
    header = ("run", "id", "started (UTC)", "status", "protocol", "steps", "max |error|", "bench")
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header))]
    for row in [header, *rows]:
        print("  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)).rstrip())
    return 0
