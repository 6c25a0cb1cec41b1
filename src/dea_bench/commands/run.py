"""`dea-bench run PROTOCOL [--bench FILE] [--out DIR] [--realtime] [--plot]`: run a protocol.

Without --bench the built-in simulated bench runs on a virtual clock (a 0-3 kV dry run
takes seconds); --realtime keeps real time. A real bench always runs on real time.
--plot opens a window that follows apex measured and predicted as rows arrive (without
a display it says so and runs on; the live-plot logic is `dea_bench.live_plot`). The
pre-flight runs first and refuses before anything is energized. Exit 0 completed,
3 aborted (the reason printed and recorded), 2 invalid input, 1 failed or not made safe.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from dea_bench.bench import BenchConfig, load_bench, open_bench
from dea_bench.clock import Clock, RealClock, VirtualClock
from dea_bench.commands.check import print_refused
from dea_bench.commands.paths import existing_file, output_dir
from dea_bench.errors import UsageError
from dea_bench.hv_off import OPERATOR_ACTION
from dea_bench.live import LiveGroup, make_live
from dea_bench.preflight import preflight
from dea_bench.protocol import Protocol, load_protocol
from dea_bench.record import (
    Recorder,
    check_free_space,
    claim_run_dir,
    default_run_dir,
    estimated_run_bytes,
    release_run_dir,
)
from dea_bench.runner import RunResult, run_protocol, sigterm_stops

RUN_REFUSED = "dea-bench run: REFUSED by the pre-flight, nothing energized; "


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("run", help="run a protocol (default: on the built-in simulated bench)")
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
    parser.set_defaults(handler=_run)


def run_size_bytes(protocol: Protocol, config: BenchConfig) -> int:
    """Estimate the run folder's size in bytes from the step count, the frame policy and the camera."""
    n_steps = len(protocol.cases()) * protocol.spec.voltage.step_count()
    camera = config.camera
    width, height = camera.width or 1280, camera.height or 960  # the simulated camera's default
    frames = protocol.frame_policy().planned_frames(n_steps)
    return estimated_run_bytes(n_steps, frames, width * height, colour=not config.simulated)


def choose_clock(config: BenchConfig, realtime: bool) -> Clock:
    """Return the virtual clock for a simulated dry run, else the real one."""
    simulation = config.simulation
    if simulation is None or realtime or simulation.realtime:
        return RealClock()
    return VirtualClock()


def run_recorder(run_dir: Path, protocol_path: Any, protocol_text: str, bench_path: Any, **kwargs: Any) -> Recorder:
    """Return the run folder's Recorder, with the protocol and bench files' paths and text."""
    bench_file = Path(bench_path) if bench_path else None
    return Recorder(
        run_dir,
        protocol_path=Path(protocol_path).resolve(),
        protocol_text=protocol_text,
        bench_path=bench_file.resolve() if bench_file else None,
        bench_text=bench_file.read_text(encoding="utf-8") if bench_file else None,
        **kwargs,
    )


class BenchHolder:
    """The open bench, replaced when a simulated bench is reopened for another pipe."""

    def __init__(self, config: BenchConfig, clock: Clock, protocol: Protocol) -> None:
        self.config = config
        self.clock = clock
        self.protocol = protocol
        self.bench = open_bench(config, clock, protocol.membrane(protocol.cases()[0].radius_m))

    def change_specimen(self, membrane: Any) -> Any:
        """Mount another pipe: reopen a simulated bench, or ask the operator (HV is at 0)."""
        if not self.config.simulated:
            input(f"HV is off. Mount the pipe with a = {membrane.radius_m * 1e3:g} mm, then press Enter: ")
            return None
        old = self.bench
        failures = old.make_safe()
        old.close()
        if failures:
            raise RuntimeError(f"the simulated bench could not be made safe before reopening: {failures}")
        self.bench = open_bench(self.config, self.clock, membrane)
        return self.bench


def execute(
    protocol_path: Path,
    bench_path: Path | None,
    out_dir: Path | None,
    realtime: bool,
    stream: Any = None,
    plot: bool = False,
) -> tuple[RunResult | None, Path | None]:
    """Validate, pre-flight, open the bench, run, close. Return (result, run folder).

    The result is None when the pre-flight refused (problems printed on stderr).
    """
    from dea_bench.uniaxial.protocol import protocol_kind

    if protocol_kind(protocol_path) == "uniaxial":  # its own schema and step loop, the same safety
        from dea_bench.uniaxial.runner import execute_uniaxial

        if plot:
            logging.getLogger(__name__).warning("--plot: a uniaxial study has no apex plot; running without it")

        return execute_uniaxial(protocol_path, bench_path, out_dir, realtime, stream)
    protocol = load_protocol(protocol_path)
    config = load_bench(bench_path)
    checks, problems = preflight(protocol, config)
    if problems:
        print_refused(problems, RUN_REFUSED)
        return None, None
    clock = choose_clock(config, realtime)
    # Claimed before anything opens: an unwritable, busy or non-empty folder is found now.
    run_dir = claim_run_dir(out_dir or default_run_dir(Path("runs"), protocol.name))
    try:
        check_free_space(run_dir, run_size_bytes(protocol, config))
    except UsageError:
        release_run_dir(run_dir)
        raise
    live = make_live(stream)
    if plot:
        from dea_bench.live_plot import open_live_plot

        live = LiveGroup(live, open_live_plot(protocol, keep_open=True))
    with sigterm_stops() as stop_event:
        holder = None
        try:
            try:
                holder = BenchHolder(config, clock, protocol)
            except BaseException:
                release_run_dir(run_dir)  # a bench that cannot open leaves no run folder
                raise
            recorder = run_recorder(run_dir, protocol_path, protocol.text, bench_path)
            result = run_protocol(
                protocol,
                holder.bench,
                recorder,
                clock,
                stop_event,
                live=live,
                change_specimen=holder.change_specimen,
                checks=checks,
            )
        finally:
            if holder is not None:
                holder.bench.close()
    return result, run_dir


def _run(args: argparse.Namespace) -> int:
    result, run_dir = execute(args.protocol, args.bench, args.out, args.realtime, plot=args.plot)
    if result is None:
        return 2
    print(f"record: {run_dir}")
    if result.hv_off_verified is False:
        print(f"dea-bench run: DANGER: {OPERATOR_ACTION}", file=sys.stderr)
    if result.status != "completed" or not result.safe:
        print(f"dea-bench run: {result.status}: {result.reason}: {result.detail}", file=sys.stderr)
    return result.exit_code
