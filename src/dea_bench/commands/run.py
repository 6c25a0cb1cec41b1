"""`dea-bench run PROTOCOL [--bench FILE] [--out DIR] [--realtime] [--plot] [--view [PORT]]`: run a protocol.

Without --bench the built-in simulated bench runs on a virtual clock (a 0-3 kV dry run
takes seconds); --realtime keeps real time. A real bench always runs on real time.
--plot opens a window that follows apex measured and predicted as rows arrive (without
a display it says so and runs on; the live-plot logic is `dea_bench.protocols.balloon.live_plot`).
--view serves a live page on 127.0.0.1 (the latest frame with its overlay, the kind's panel:
a sweep's apex against voltage with the prediction, a wave's apex against time, a strip's
thickness strain; the HV trace; a Stop button that stops the run as Ctrl-C does:
`dea_bench.run.live_page`) while the command runs. The
pre-flight runs first and refuses before anything is energized (a slow one, the full solve,
says so and shows its progress on stderr). Exit 0 completed,
3 aborted (the reason printed and recorded), 2 invalid input, 1 failed or not made safe.
"""

from __future__ import annotations

import argparse
import sys

from dea_bench.commands.about import about
from dea_bench.commands.check import print_refused
from dea_bench.commands.paths import existing_file, output_dir
from dea_bench.core.units import format_quantity, format_uncertainty
from dea_bench.run.live import make_check_progress
from dea_bench.safety.hv_off import OPERATOR_ACTION
from dea_bench.session import Refused, execute_run

RUN_REFUSED = "dea-bench run: REFUSED by the pre-flight, nothing energized; "


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run", help="run a protocol (default: on the built-in simulated bench)", **about("run")
    )
    parser.add_argument("protocol", type=existing_file("protocol file", (".toml",)), help="protocol file (TOML)")
    parser.add_argument(
        "--bench",
        type=existing_file("bench file", (".toml",)),
        default=None,
        help="bench file (default: the built-in simulated bench)",
    )
    parser.add_argument(
        "--out", type=output_dir("run folder"), default=None, help="run folder (default runs/<timestamp>-<name>)"
    )
    parser.add_argument("--realtime", action="store_true", help="simulated bench on real time, not virtual")
    parser.add_argument(
        "--plot", action="store_true", help="a live plot window of apex measured and predicted (needs a display)"
    )
    parser.add_argument(
        "--view",
        type=_port,
        nargs="?",
        const=DEFAULT_VIEW_PORT,
        default=None,
        metavar="PORT",
        help=f"a live page on http://127.0.0.1:PORT/ (default {DEFAULT_VIEW_PORT}): the frame, the kind's panel "
        "(apex against voltage or time, or thickness strain), the HV trace and a Stop button",
    )
    parser.set_defaults(handler=_run)


DEFAULT_VIEW_PORT = 8765


def _port(text: str) -> int:
    """A TCP port for --view: 0 (any free one) to 65535."""
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--view PORT must be a whole number, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"--view PORT must be 0..65535, got {port}")
    return port


def _run(args: argparse.Namespace) -> int:
    outcome = execute_run(
        args.protocol,
        args.bench,
        args.out,
        realtime=args.realtime,
        plot=args.plot,
        view=args.view,
        progress=make_check_progress(sys.stderr),  # a slow pre-flight says so, on stderr
    )
    if isinstance(outcome, Refused):
        print_refused(outcome.problems, RUN_REFUSED)
        return 2
    fit = outcome.fit
    if fit is not None:  # a uniaxial study: its modulus and material files
        print(
            f"E = {format_quantity(fit.youngs_modulus_pa, 'MPa', fit.uncertainty_pa)} "
            f"+- {format_uncertainty(fit.uncertainty_pa, 'Pa')} "
            f"({fit.n_points_used} points, {len(fit.outliers)} outliers flagged, {len(fit.excluded)} excluded)\n"
            f"  {fit.uncertainty_text()}"
        )
        for path in outcome.material_paths:
            print(f"material: {path}")
    result = outcome.result
    print(f"record: {outcome.run_dir}")
    if result.hv_off_verified is False:
        print(f"dea-bench run: DANGER: {OPERATOR_ACTION}", file=sys.stderr)
    if result.status != "completed" or not result.safe:
        print(f"dea-bench run: {result.status}: {result.reason}: {result.detail}", file=sys.stderr)
    if outcome.window is not None:  # the bench is closed and the record finished: now wait for the user
        note = getattr(outcome.window, "closing_note", "close the plot window to finish")
        print(f"record: {outcome.run_dir} ({note})", file=sys.stderr)
        outcome.window.wait_closed()
    return result.exit_code
