"""One run or check from files to result: load, pre-flight, claim the folder, open, run, close.

This is what `dea-bench run` and `dea-bench check` do and what the Python API
(`dea_bench.api`) calls: every function returns a value (a `Refused` with the problems,
a `RunOutcome`, a `ProtocolCheck`) and prints nothing. Every protocol kind takes this
one path (`dea_bench.protocols.registry`); only its `execute` (the bench it opens and
its step loop over the guard) differs.
"""

from __future__ import annotations

import logging
import threading
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dea_bench.bench.config import BenchConfig, load_bench
from dea_bench.bench.open import Bench
from dea_bench.core.clock import Clock, RealClock, VirtualClock
from dea_bench.core.errors import InstrumentError
from dea_bench.core.interrupts import Terminated, sigterm_stops, sigusr1_pauses
from dea_bench.protocols.common import CheckProgress, ProtocolCheck, ProtocolKind, Report, RunContext
from dea_bench.protocols.registry import kind_of_run, load_any
from dea_bench.run.record import (
    Recorder,
    check_free_space,
    claim_run_dir,
    default_run_dir,
    release_run_dir,
    stopped_before_start,
)
from dea_bench.safety.guard import RunResult
from dea_bench.safety.watchdog_check import (
    current_monitor_problems,
    measure_rate,
    rate_problems,
    runs_on_real_clock,
    watchdog_rate_check,
)

log = logging.getLogger(__name__)

BENCH_GIVEN_IN_PYTHON = "(a BenchConfig given in Python)"


@dataclass(frozen=True)
class Refused:
    """The pre-flight (or the open bench's own check) refused: nothing was energized."""

    problems: list[str]


@dataclass(frozen=True)
class RunOutcome:
    """A run that started: how it ended (the guard's RunResult), its folder and run id.

    `fit` and `material_paths`: a uniaxial study's fit and material files; `window`: the
    live plot, still open after the run. `status` is "completed", "aborted" or "failed";
    `exit_code` is the command's (0, 3, 1).
    """

    result: RunResult
    run_dir: Path
    run_id: str = ""
    kind: str = "balloon"
    fit: Any = None
    material_paths: list[str] = field(default_factory=list)
    window: Any = None

    @property
    def status(self) -> str:
        return self.result.status

    @property
    def reason(self) -> str:
        return self.result.reason

    @property
    def detail(self) -> str:
        return self.result.detail

    @property
    def steps_completed(self) -> int:
        return self.result.steps_completed

    @property
    def steps_planned(self) -> int:
        return self.result.steps_planned

    @property
    def safe(self) -> bool:
        return self.result.safe

    @property
    def exit_code(self) -> int:
        return self.result.exit_code

    def report(self, **kwargs: Any) -> Report:
        """Write the run's plots and summary (the kind's report) and return them."""
        return make_report(self.run_dir, **kwargs)


def bench_config(bench: BenchConfig | Path | str | None) -> BenchConfig:
    """Return a BenchConfig: as given, loaded from a bench file, or the built-in simulated bench (None)."""
    if isinstance(bench, BenchConfig):
        return bench
    return load_bench(None if bench is None else Path(bench))


def choose_clock(config: BenchConfig, realtime: bool) -> Clock:
    """Return the virtual clock for a simulated dry run, else the real one (one rule: runs_on_real_clock)."""
    return RealClock() if runs_on_real_clock(config, realtime) else VirtualClock()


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


def check_protocol(
    protocol: Any, bench: BenchConfig | Path | str | None = None, *, progress: CheckProgress | None = None
) -> ProtocolCheck:
    """Validate and pre-flight a protocol (a path or a protocol object) against a bench; nothing energized.

    When the bench runs on a real clock, the watchdog's achievable sample rate is measured
    on a meter session of its own (a simulated bench's simulators are started for it).
    `progress` hears of a pre-flight that will take long (a model of the slow cost class).
    """
    kind, protocol = load_any(protocol)
    config = bench_config(bench)
    result = kind.check(protocol, config, progress=progress)
    rate, notes = watchdog_rate_check(config)
    result.problems.extend(rate)
    result.notes.extend(current_monitor_problems(config)[1] + notes)
    return result


def execute_run(
    protocol: Any,
    bench: BenchConfig | Path | str | None = None,
    out_dir: Path | str | None = None,
    *,
    realtime: bool = False,
    clock: Clock | None = None,
    stream: Any = None,
    plot: bool = False,
    live: Any = None,
    table: bool = True,
    on_step: Any = None,
    stop_event: threading.Event | None = None,
    pause_event: threading.Event | None = None,
    view: int | None = None,
    progress: CheckProgress | None = None,
) -> RunOutcome | Refused:
    """Validate, pre-flight, claim the run folder, open the bench, run, close: any kind, any face.

    `protocol`: a path or a protocol object; `bench`: a bench file, a BenchConfig or None
    (the built-in simulated bench). `Refused` when the pre-flight, the free disk or the
    open bench's watchdog-rate check refuses (nothing energized, no run folder left).
    `stream`: where the live table goes (None: the terminal); `live`: a live display of
    the caller's instead; `table=False`: no live table (the Python API's default);
    `plot`: the live plot window (balloon runs). `stop_event`: set it to stop the run;
    without one, SIGTERM stops a run started on the main thread. `pause_event`: set it to
    pause a cyclic run (HV off, verified), clear it to resume; without one, SIGUSR1 toggles it.
    `view`: serve the live page (every kind: its panel) on 127.0.0.1 at this port (0: any free one).
    `progress`: hears of a pre-flight that will take long (`check_protocol`).
    """
    kind, protocol = load_any(protocol)
    config = bench_config(bench)
    check = kind.check(protocol, config, progress=progress)
    if check.problems:
        return Refused(check.problems)
    clock = clock or choose_clock(config, realtime)
    on_main = threading.current_thread() is threading.main_thread()
    stops: Any = sigterm_stops() if stop_event is None and on_main else nullcontext(stop_event or threading.Event())
    # SIGUSR1 pauses and resumes a kind that can (the cyclic kind); `pause_event` is the Python API's.
    pauses: Any = sigusr1_pauses() if pause_event is None and on_main else nullcontext(pause_event or threading.Event())
    # SIGTERM stops from before the claim on: the folder is never left "claimed" (issue 27).
    with stops as event:
        # Claimed before anything opens: an unwritable, busy or non-empty folder is found now.
        run_dir = claim_run_dir(Path(out_dir) if out_dir is not None else default_run_dir(Path("runs"), protocol.name))
        try:
            check_free_space(run_dir, kind.run_size_bytes(protocol, config))
            display, window = _live_display(kind, protocol, stream if table else None, live, plot, table)
            if view is not None:  # the live page, beside whatever else shows the run
                display, window = _live_page(kind, protocol, run_dir, event, view, display)

            def make_recorder(**kwargs: Any) -> Recorder:
                recorder = run_recorder(run_dir, protocol.path, protocol.text, _bench_path(bench), **kwargs)
                if isinstance(bench, BenchConfig):  # not a file: record the configuration itself
                    recorder.update(bench={"path": BENCH_GIVEN_IN_PYTHON, "content": bench.model_dump_json()})
                return recorder

            context = RunContext(
                protocol, config, clock, run_dir, event, make_recorder, display, on_step, check, _refuse_on(clock)
            )
            with pauses as pause:
                context.pause_event = pause
                outcome = kind.execute(context)
        except Terminated:  # SIGTERM before the run started: run.json says so, for whoever sent it
            stopped_before_start(run_dir, Terminated.reason)
            raise
        except BaseException:
            release_run_dir(run_dir)  # only a folder still merely claimed: a bench that did not open, a Ctrl-C
            raise
    if outcome.result is None:
        release_run_dir(run_dir)
        return Refused(outcome.refused)
    return RunOutcome(
        outcome.result, run_dir, outcome.run_id, kind.name, outcome.fit, outcome.material_paths, window=window
    )


def make_report(run_dir: Path | str, **kwargs: Any) -> Report:
    """Write a recorded run's plots and summary by its kind's report; return what was written."""
    return kind_of_run(Path(run_dir)).report(Path(run_dir), **kwargs)


def _bench_path(bench: BenchConfig | Path | str | None) -> Path | str | None:
    return bench if isinstance(bench, (str, Path)) else None


def _live_display(
    kind: ProtocolKind, protocol: Any, stream: Any, live: Any, plot: bool, table: bool
) -> tuple[Any, Any]:
    """Return (the live display, the plot window or None): the table on `stream`, or the caller's `live`."""
    from dea_bench.run.live import LiveGroup, make_live

    display: Any = live if live is not None else (make_live(stream, kind.name) if table else None)
    if not plot:
        return display, None
    if kind.name != "balloon":
        log.warning("--plot: a %s study has no apex plot; running without it", kind.name)
        return display, None
    from dea_bench.protocols.balloon.live_plot import open_live_plot

    window = open_live_plot(protocol)
    return LiveGroup(display, window), window


def _live_page(kind: ProtocolKind, protocol: Any, run_dir: Path, stop: Any, port: int, display: Any) -> tuple[Any, Any]:
    """Return (the display with the live page added, the page), the page drawing the kind's panel."""
    from dea_bench.run import live_page
    from dea_bench.run.live import LiveGroup

    if kind.live_panel is None:
        log.warning("--view: a %s run has no live page; running without it", kind.name)
        return display, None
    page = live_page.LivePage(protocol.name, run_dir, stop, kind.live_panel(), port)
    return LiveGroup(display, page), page


def _refuse_on(clock: Clock) -> Any:
    """Return the open bench's own check: on a real clock, the watchdog's measured rate."""

    def refuse(bench: Bench) -> list[str]:
        return watchdog_refusal(bench, clock)

    return refuse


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
