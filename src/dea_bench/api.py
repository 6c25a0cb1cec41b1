"""The Python interface for scripts and notebooks: the command line's work, as functions.

`import dea_bench as db` gives these (and the model, vision and report functions) by
name; docs/python.md shows them at work. Numbers are SI floats, as everywhere inside
dea-bench (`pressure_pa`, `voltage_v`); files are read with their units.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dea_bench.bench.config import BenchConfig, load_bench
from dea_bench.bench.open import Bench
from dea_bench.core.clock import Clock, RealClock, VirtualClock
from dea_bench.core.errors import ConfigError, UsageError
from dea_bench.protocols.balloon.preflight import StepCheck, preflight
from dea_bench.protocols.balloon.protocol import Protocol, load_protocol


class PreflightRefused(ConfigError):
    """The pre-flight refused the protocol on this bench; `problems` lists every reason."""


@dataclass(frozen=True)
class RunOutcome:
    """How a run ended, and where its record is.

    `status` is "completed", "aborted" or "failed"; `exit_code` is the command's (0, 3, 1).
    """

    status: str
    reason: str
    detail: str
    steps_completed: int
    steps_planned: int
    safe: bool
    exit_code: int
    run_dir: Path
    run_id: str

    def report(self, **kwargs: Any) -> Any:
        """Write the run's plots and summary (`make_report`) and return them."""
        from dea_bench.protocols.balloon.report import make_report

        return make_report(self.run_dir, **kwargs)


def bench_config(bench: BenchConfig | Path | str | None) -> BenchConfig:
    """Return a BenchConfig: as given, loaded from a bench file, or the built-in simulated bench (None)."""
    if isinstance(bench, BenchConfig):
        return bench
    return load_bench(None if bench is None else Path(bench))


def default_clock(config: BenchConfig, realtime: bool = False) -> Clock:
    """Return the virtual clock for a simulated bench (unless `realtime`), else the real one."""
    simulation = config.simulation
    if simulation is None or realtime or simulation.realtime:
        return RealClock()
    return VirtualClock()


def open_bench(
    bench: BenchConfig | Path | str | None = None,
    clock: Clock | None = None,
    specimen: Any = None,
) -> Bench:
    """Open every instrument of a bench (None: the built-in simulated bench) and return it.

    Use it as a context manager: leaving the block makes the bench safe (HV off first)
    and closes it. `clock` defaults to a virtual clock on a simulated bench (pass the
    same clock to `bench.pressure_head.set_pressure_pa(p, clock)`); `specimen` is the
    simulated membrane (a `Membrane`; default the paper's).
    """
    from dea_bench.bench.open import open_bench as _open_bench

    config = bench_config(bench)
    return _open_bench(config, clock or default_clock(config), specimen)


def check_protocol(
    protocol: Protocol | Path | str, bench: BenchConfig | Path | str | None = None
) -> tuple[list[StepCheck], list[str]]:
    """Validate and pre-flight a protocol on a bench: (every step's check, every problem).

    An empty problem list means the protocol may run on that bench.
    """
    protocol = protocol if isinstance(protocol, Protocol) else load_protocol(protocol)
    return preflight(protocol, bench_config(bench))


def run_protocol(
    protocol: Protocol | Path | str,
    bench: BenchConfig | Path | str | None = None,
    *,
    out: Path | str | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
    live: Any = None,
    clock: Clock | None = None,
    stop_event: threading.Event | None = None,
) -> RunOutcome:
    """Pre-flight, open the bench, run the protocol, record it; return how it ended.

    Raises PreflightRefused (every problem listed, nothing opened or energized) when the
    pre-flight refuses. `out`: the run folder (default runs/<time>-<name>). `on_step(row)`
    is called with each recorded steps.csv row (a dict, SI) as it is written: a
    notebook's live plot. `live`: a live display (`dea_bench.run.live`), e.g. a LivePlot.
    `stop_event`: set it (from another thread) to stop the run; SIGTERM sets it too when
    called from the main thread. However the run ends, the bench is made safe and closed.
    """
    from dea_bench.core.interrupts import sigterm_stops
    from dea_bench.protocols.balloon.loop import run_protocol as _run_protocol
    from dea_bench.run.record import claim_run_dir, default_run_dir, release_run_dir
    from dea_bench.session import BenchSession, run_recorder

    path = None if isinstance(protocol, Protocol) else Path(protocol)
    if path is not None:
        from dea_bench.protocols.uniaxial.protocol import protocol_kind

        if protocol_kind(path) == "uniaxial":
            raise UsageError(f"{path}: a uniaxial study runs from the command line: dea-bench run {path}")
    protocol = protocol if isinstance(protocol, Protocol) else load_protocol(protocol)
    config = bench_config(bench)
    bench_path = bench if isinstance(bench, (str, Path)) else None
    checks, problems = preflight(protocol, config)
    if problems:
        raise PreflightRefused(problems)
    clock = clock or default_clock(config)
    # Claimed before anything opens: a busy, non-empty or unwritable folder is refused now.
    run_dir = claim_run_dir(Path(out) if out is not None else default_run_dir(Path("runs"), protocol.name))
    in_main = threading.current_thread() is threading.main_thread()
    stops = sigterm_stops() if in_main and stop_event is None else nullcontext(stop_event or threading.Event())
    with stops as event:
        holder = None
        try:
            try:
                holder = BenchSession(config, clock, protocol)
            except BaseException:
                release_run_dir(run_dir)  # a bench that cannot open leaves no run folder
                raise
            recorder = run_recorder(run_dir, protocol.path, protocol.text, bench_path)
            if isinstance(bench, BenchConfig):  # not a file: record the configuration itself
                recorder.update(bench={"path": "(a BenchConfig given in Python)", "content": bench.model_dump_json()})
            result = _run_protocol(
                protocol,
                holder.bench,
                recorder,
                clock,
                event,
                live=live,
                change_specimen=holder.remount,
                checks=checks,
                on_step=on_step,
            )
        finally:
            if holder is not None:
                holder.close()
    return RunOutcome(
        status=result.status,
        reason=result.reason,
        detail=result.detail,
        steps_completed=result.steps_completed,
        steps_planned=result.steps_planned,
        safe=result.safe,
        exit_code=result.exit_code,
        run_dir=run_dir,
        run_id=recorder.run_id,
    )
