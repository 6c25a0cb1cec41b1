"""One run or check from files to result: load, pre-flight, claim the folder, open, run, close.

This is what `dea-bench run` and `dea-bench check` do, without the command line: every
function returns a value (a `Refused` with the problems, a `RunOutcome`, a check's
result) and prints nothing, so the commands, the tests and a notebook share it. Balloon
and uniaxial protocols take the same path; only their step loops differ.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dea_bench.bench.config import BenchConfig, load_bench
from dea_bench.bench.open import Bench, open_bench
from dea_bench.core.clock import Clock, RealClock, VirtualClock
from dea_bench.core.errors import InstrumentError, UsageError
from dea_bench.core.interrupts import sigterm_stops
from dea_bench.model.membrane import Membrane
from dea_bench.protocols.balloon.preflight import StepCheck, preflight
from dea_bench.protocols.balloon.protocol import Protocol, load_protocol
from dea_bench.run.record import (
    Recorder,
    check_free_space,
    claim_run_dir,
    default_run_dir,
    estimated_run_bytes,
    release_run_dir,
)
from dea_bench.safety.guard import RunResult
from dea_bench.safety.watchdog_check import current_monitor_problems, measure_rate, rate_problems, watchdog_rate_check

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Refused:
    """The pre-flight refused: nothing was opened or energized."""

    problems: list[str]


@dataclass
class RunOutcome:
    """A run that started: how it ended, its folder, and a uniaxial study's fit and material files."""

    result: RunResult
    run_dir: Path
    fit: Any = None  # dea_bench.protocols.uniaxial.analysis.StudyFit of a completed study
    material_paths: list[str] = field(default_factory=list)
    window: Any = None  # the live plot (dea_bench.protocols.balloon.live_plot.LivePlot), still open after the run


@dataclass(frozen=True)
class BalloonCheck:
    """`check` of a balloon protocol: the step table, every problem, and notes on the bench."""

    protocol: Protocol
    checks: list[StepCheck]
    problems: list[str]
    notes: list[str] = field(default_factory=list)
    estimated_duration_s: float = 0.0  # on this bench: its stage moves and frames included


@dataclass(frozen=True)
class UniaxialCheck:
    """`check` of a uniaxial study: the study, every problem, and notes on the bench."""

    protocol: Any  # dea_bench.protocols.uniaxial.protocol.UniaxialProtocol
    problems: list[str]
    notes: list[str] = field(default_factory=list)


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


def run_size_bytes(protocol: Protocol, config: BenchConfig) -> int:
    """Estimate the run folder's size in bytes from the step count, the frame policy and the camera."""
    n_steps = len(protocol.cases()) * protocol.spec.voltage.step_count()
    camera = config.camera
    width, height = camera.width or 1280, camera.height or 960  # the simulated camera's default
    frames = protocol.frame_policy().planned_frames(n_steps)
    return estimated_run_bytes(n_steps, frames, width * height, colour=not config.simulated)


class BenchSession:
    """The open bench of a balloon run, and how its specimen is changed between cases.

    A real bench stays open for the whole run: the operator remounts the pipe. A simulated
    bench's plant holds the specimen, so a remount closes it and opens a new one with the
    new membrane: `remount` then returns that bench, which the run goes on with.
    """

    def __init__(self, config: BenchConfig, clock: Clock, protocol: Protocol) -> None:
        self.config = config
        self.clock = clock
        self.protocol = protocol
        self.bench: Bench = open_bench(config, clock, protocol.membrane(protocol.cases()[0].radius_m))

    def remount(self, membrane: Membrane) -> Bench | None:
        """Mount another pipe (HV is off): ask the operator, or reopen a simulated bench and return it."""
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

    def close(self) -> None:
        """Close the bench now open."""
        self.bench.close()


def execute_run(
    protocol_path: Path,
    bench_path: Path | None,
    out_dir: Path | None,
    realtime: bool,
    stream: Any = None,
    plot: bool = False,
) -> RunOutcome | Refused:
    """Validate, pre-flight, claim the run folder, open the bench, run, close; balloon or uniaxial.

    `plot`: a live plot window of apex measured and predicted (balloon protocols only).
    """
    from dea_bench.protocols.uniaxial.protocol import protocol_kind

    if protocol_kind(protocol_path) == "uniaxial":  # its own schema and step loop, the same guard
        if plot:
            log.warning("--plot: a uniaxial study has no apex plot; running without it")
        return execute_uniaxial(protocol_path, bench_path, out_dir, realtime, stream)
    return execute_balloon(protocol_path, bench_path, out_dir, realtime, stream, plot)


def execute_balloon(
    protocol_path: Path,
    bench_path: Path | None,
    out_dir: Path | None,
    realtime: bool,
    stream: Any = None,
    plot: bool = False,
) -> RunOutcome | Refused:
    """Run a balloon protocol; `Refused` when the pre-flight refuses (nothing opened)."""
    from dea_bench.protocols.balloon.loop import run_protocol
    from dea_bench.run.live import LiveGroup, make_live

    protocol = load_protocol(protocol_path)
    config = load_bench(bench_path)
    checks, problems = preflight(protocol, config)
    if problems:
        return Refused(problems)
    clock = choose_clock(config, realtime)
    # Claimed before anything opens: an unwritable, busy or non-empty folder is found now.
    run_dir = claim_run_dir(out_dir or default_run_dir(Path("runs"), protocol.name))
    try:
        check_free_space(run_dir, run_size_bytes(protocol, config))
    except UsageError:
        release_run_dir(run_dir)
        raise
    live: Any = make_live(stream)
    window = None
    if plot:
        from dea_bench.protocols.balloon.live_plot import open_live_plot

        window = open_live_plot(protocol)
        live = LiveGroup(live, window)
    with sigterm_stops() as stop_event:
        session = None
        try:
            try:
                session = BenchSession(config, clock, protocol)
            except BaseException:
                release_run_dir(run_dir)  # a bench that cannot open leaves no run folder
                raise
            refused = watchdog_refusal(session.bench, clock)
            if refused:
                release_run_dir(run_dir)
                return Refused(refused)
            recorder = run_recorder(run_dir, protocol_path, protocol.text, bench_path)
            result = run_protocol(
                protocol,
                session.bench,
                recorder,
                clock,
                stop_event,
                live=live,
                change_specimen=session.remount,
                checks=checks,
            )
        finally:
            if session is not None:
                session.close()
    return RunOutcome(result, run_dir, window=window)


def execute_uniaxial(
    protocol_path: Path, bench_path: Path | None, out_dir: Path | None, realtime: bool, stream: Any = None
) -> RunOutcome | Refused:
    """Run a uniaxial study; `Refused` when the pre-flight refuses (nothing opened).

    A simulated bench writes the material file only into the run folder (a dry run must
    not overwrite a measured material); a real bench also writes the protocol's `material`.
    """
    from dea_bench.protocols.uniaxial.loop import (
        COLUMNS,
        Operator,
        PromptOperator,
        preflight_problems,
        run_uniaxial,
        simulated_rig,
    )
    from dea_bench.protocols.uniaxial.protocol import load_uniaxial
    from dea_bench.run.live import make_live

    protocol = load_uniaxial(protocol_path)
    config = load_bench(bench_path)
    problems = preflight_problems(protocol, config)
    if problems:
        return Refused(problems)
    clock = choose_clock(config, realtime)
    run_dir = claim_run_dir(Path(out_dir) if out_dir else default_run_dir(Path("runs"), protocol.name))
    recorder = run_recorder(run_dir, protocol_path, protocol.text, bench_path, columns=COLUMNS)
    with sigterm_stops() as stop_event:
        bench = None
        try:
            bench = open_bench(config, clock, None)
            refused = watchdog_refusal(bench, clock)
            if refused:
                return Refused(refused)
            simulated = bench.plant is not None
            operator: Operator
            if simulated:
                bench.camera, operator = simulated_rig(bench, clock)
            else:
                operator = PromptOperator()
            paths = [run_dir / "material.toml"] + ([] if simulated else [protocol.material_path])
            outcome = run_uniaxial(
                protocol,
                bench,
                recorder,
                clock,
                stop_event,
                operator=operator,
                live=make_live(stream),
                simulated=simulated,
                material_paths=paths,
            )
        finally:
            if bench is not None:
                bench.close()
    return RunOutcome(outcome.result, run_dir, outcome.fit, outcome.material_paths)


def check_protocol(protocol_path: Path, bench_path: Path | None) -> BalloonCheck | UniaxialCheck:
    """Validate and pre-flight a protocol against a bench file; nothing is energized.

    When the bench runs on a real clock, the watchdog's achievable sample rate is measured
    on a meter session of its own (a simulated bench's simulators are started for it).
    """
    from dea_bench.protocols.uniaxial.loop import preflight_problems
    from dea_bench.protocols.uniaxial.protocol import load_uniaxial, protocol_kind

    if protocol_kind(protocol_path) == "uniaxial":
        study = load_uniaxial(protocol_path)
        config = load_bench(bench_path)
        problems = preflight_problems(study, config)
        notes = _watchdog_notes(config, problems)
        return UniaxialCheck(study, problems, notes)
    protocol = load_protocol(protocol_path)
    config = load_bench(bench_path)
    checks, problems = preflight(protocol, config)
    notes = _watchdog_notes(config, problems)
    return BalloonCheck(
        protocol, checks, problems, notes, estimated_duration_s=protocol.estimated_duration_s(config.timing())
    )


def _watchdog_notes(config: BenchConfig, problems: list[str]) -> list[str]:
    """Add the watchdog's rate problems to `problems`; return the notes on it."""
    rate_problems, notes = watchdog_rate_check(config)
    problems += rate_problems
    return current_monitor_problems(config)[1] + notes


def watchdog_refusal(bench: Bench, clock: Clock) -> list[str]:
    """On a real clock, measure the watchdog's rate on the open bench (nothing energized); its problems."""
    if not isinstance(clock, RealClock):
        return []
    try:
        sessions = bench.open_watchdog()
        if sessions is None:
            return []
        try:
            measurement = measure_rate(sessions)
        finally:
            sessions.close()
    except InstrumentError as exc:
        return [f"watchdog: its sample rate could not be measured (nothing was energized): {exc}"]
    return rate_problems(bench.config.watchdog_rate_hz, measurement)
