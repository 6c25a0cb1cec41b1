"""`dea-bench report RUN_DIR [--reference CSV]`: plots (PNG) and a text summary of a recorded run.

A damaged record is said first, one `record:` line each, and the report drawn from what is
left (a torn last row, an unreadable event line, missing frames, steps.csv missing). A
folder it cannot be drawn from at all is exit 2 and one line naming the file and what is
wrong: no run.json, run.json a folder, not JSON, not a JSON object, or a field of the wrong
type (status = 5); steps.csv, events.jsonl or monitor.csv a folder or unreadable.
"""

from __future__ import annotations

import argparse
import logging
import os

from dea_bench.commands.about import about
from dea_bench.commands.paths import existing_dir, existing_file
from dea_bench.core.errors import UsageError
from dea_bench.core.pathnames import path_problem

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("report", help="plot a recorded run and summarise its errors", **about("report"))
    parser.add_argument("run_dir", type=existing_dir("run folder"), help="a run folder (with run.json and steps.csv)")
    parser.add_argument(
        "--profiles",
        type=int,
        default=3,
        help="how many steps to draw profiles for, 0 to 20 (default 3; 0: no profiles.png)",
    )
    parser.add_argument(
        "--reference",
        type=existing_file("reference file", (".csv",)),
        default=None,
        help="CSV of reference points to overlay (voltage_kv,apex_mm / radius_mm,apex_mm / "
        "pressure_kpa,apex_mm, or r_mm,deflection_mm for a profile)",
    )
    parser.set_defaults(handler=_report)


def _report(args: argparse.Namespace) -> int:
    if not os.path.lexists(args.run_dir / "run.json"):
        raise UsageError(f"RUN_DIR {str(args.run_dir)!r} has no run.json: not a run folder")
    if not (0 <= args.profiles <= 20):
        raise UsageError(f"--profiles {args.profiles} must be between 0 and 20 (0: no profiles)")
    from dea_bench.core.errors import RecordLost
    from dea_bench.run.record import check_record

    try:
        damage = check_record(args.run_dir)
    except RecordLost as exc:  # nothing to draw from: run.json unreadable, steps.csv a folder, ...
        raise UsageError(str(exc)) from None
    for line in damage:  # said first: what follows is drawn from what is left
        print(f"record: {line}")
    from dea_bench.session import make_report

    try:
        report = make_report(args.run_dir, profile_steps=args.profiles, reference=args.reference)
    except RecordLost as exc:  # a file check_record does not read (monitor.csv a folder, ...)
        raise UsageError(str(exc)) from None
    except OSError as exc:  # the plots and summary.txt are written into the run folder
        raise UsageError(f"{args.run_dir}: the report cannot be written there: {path_problem(exc)}") from None
    except (ValueError, TypeError, KeyError, AttributeError, IndexError) as exc:
        # A record that passed check_record and still holds what the report cannot read (a cell
        # that is no number where one is needed, a table of run.json with fields of other types):
        # one line, not a traceback (-vv logs it).
        log.debug("report of %s", args.run_dir, exc_info=True)
        raise UsageError(
            f"{args.run_dir}: the record cannot be reported: {type(exc).__name__}: {str(exc)[:160]} "
            "(run.json or steps.csv holds what the report cannot read; -vv shows where)"
        ) from None
    print(report.summary)
    from dea_bench.bench.identity import describe_instruments
    from dea_bench.run.record import read_run

    for line in describe_instruments(read_run(args.run_dir)):  # what the run talked to
        print(line)
    for path in report.plots:
        print(f"plot: {path}")
    return 0
