"""The Python interface for scripts and notebooks: the command line's work, as functions.

`import dea_bench as db` gives these (and the model, vision and report functions) by
name; docs/python.md shows them at work. Numbers are SI floats, as everywhere inside
dea-bench (`pressure_pa`, `voltage_v`); files are read with their units. A check or a
run here takes the same path as `dea-bench check` and `dea-bench run`
(`dea_bench.session`): the same refusals, the same record.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dea_bench.bench.config import BenchConfig
from dea_bench.bench.open import Bench
from dea_bench.core.clock import Clock
from dea_bench.core.errors import ConfigError
from dea_bench.protocols.common import CheckProgress
from dea_bench.protocols.preflight import StepCheck
from dea_bench.run.live import make_check_progress
from dea_bench.session import RunOutcome, bench_config, choose_clock, execute_run
from dea_bench.session import check_protocol as _check_protocol

__all__ = ["PreflightRefused", "RunOutcome", "check_protocol", "default_clock", "open_bench", "run_protocol"]


class PreflightRefused(ConfigError):
    """The pre-flight refused the protocol on this bench; `problems` lists every reason."""


def default_clock(config: BenchConfig, realtime: bool = False) -> Clock:
    """Return the virtual clock for a simulated bench (unless `realtime`), else the real one."""
    return choose_clock(config, realtime)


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


def _progress(progress: CheckProgress | bool) -> CheckProgress | None:
    """True: a slow pre-flight says so and shows each step on stderr, as `dea-bench check` does
    (a fast one prints nothing); False: nothing; else the caller's own CheckProgress."""
    if progress is True:
        return make_check_progress(sys.stderr)
    return None if progress is False else progress


def check_protocol(
    protocol: Any, bench: BenchConfig | Path | str | None = None, *, progress: CheckProgress | bool = True
) -> tuple[list[StepCheck], list[str]]:
    """Validate and pre-flight a protocol on a bench: (every step's check, every problem).

    An empty problem list means the protocol may run on that bench. The problems are
    `dea-bench check`'s: the model's, the bench's and the watchdog's. `progress`: a
    pre-flight that will take long (the full solve) says so and shows each step on stderr
    (True), stays silent (False), or tells a `dea_bench.protocols.common.CheckProgress` of yours.
    """
    result = _check_protocol(protocol, bench, progress=_progress(progress))
    return result.checks, result.problems


def run_protocol(
    protocol: Any,
    bench: BenchConfig | Path | str | None = None,
    *,
    out: Path | str | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
    live: Any = None,
    clock: Clock | None = None,
    stop_event: threading.Event | None = None,
    pause_event: threading.Event | None = None,
    progress: CheckProgress | bool = True,
) -> RunOutcome:
    """Pre-flight, open the bench, run the protocol, record it; return how it ended.

    Raises PreflightRefused (every problem listed, nothing energized) when the pre-flight,
    the free disk or the watchdog's measured rate refuses. `out`: the run folder (default
    runs/<time>-<name>). `on_step(row)` is called with each recorded steps.csv row (a dict,
    SI) as it is written: a notebook's live plot. `live`: a live display
    (`dea_bench.run.live`), e.g. a LivePlot (none by default). `stop_event`: set it (from another thread) to stop
    the run; SIGTERM sets it too when called from the main thread. `pause_event`: set it to
    pause a cyclic run (HV off, verified), clear it to resume (docs/cyclic.md). `progress`:
    the slow pre-flight's progress, as in `check_protocol`. However the run ends, the bench
    is made safe and closed.
    """
    outcome = execute_run(
        protocol,
        bench,
        out,
        clock=clock,
        live=live,
        table=False,
        on_step=on_step,
        stop_event=stop_event,
        pause_event=pause_event,
        progress=_progress(progress),
    )
    if not isinstance(outcome, RunOutcome):
        raise PreflightRefused(outcome.problems)
    return outcome
