"""The live display of a run: a progress bar with the bench time left and one line per step.

On a terminal it uses rich; otherwise (a pipe, a log file, a test) it prints plain
lines, one per step and one per warning, so the output stays greppable. A live display
is any object with start, tick, step, event and stop; `LiveGroup` runs several (the
lines and the plot window of `dea_bench.protocols.balloon.live_plot`); `guarded_callback` wraps a
notebook's `on_step`.

A slow pre-flight's progress (`make_check_progress`, a `protocols.common.CheckProgress`) is
shown the same two ways, on stderr: what will take long and about how long first, then each
step solved with the wall time so far and an estimate of the rest.
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

log = logging.getLogger(__name__)

# pred: the nominal prediction; cal: the prediction with the live-calibrated modulus ("-"
# before the case's first fit); error and cal err: measured minus each.
HEADER = (
    f"{'step':>4} {'case':>4} {'V set':>8} {'V mon':>8} {'I':>9} {'p':>9} {'pred':>8} {'cal':>8} {'meas':>8} "
    f"{'error':>8} {'cal err':>8}  status"
)


def _num(value: Any, scale: float, fmt: str, unit: str) -> str:
    if value is None or value == "":
        return "-"
    text = f"{float(value) * scale:{fmt}}"
    if text.lstrip().startswith("-") and float(text) == 0.0:  # -1e-10 m is no error below zero: "+0.000"
        text = text.replace("-", "+" if "+" in fmt else "", 1)
    return f"{text}{unit}"


def format_step(row: dict[str, Any]) -> str:
    """Return one live line for a step row (the steps.csv columns)."""
    return (
        f"{row['step']:>4} {row['case']:>4} "
        f"{_num(row.get('voltage_set_v'), 1e-3, '6.2f', 'kV'):>8} "
        f"{_num(row.get('voltage_monitor_v'), 1e-3, '6.2f', 'kV'):>8} "
        f"{_num(row.get('current_a'), 1e6, '6.2f', 'uA'):>9} "
        f"{_num(row.get('pressure_measured_pa') or row.get('pressure_set_pa'), 1e-3, '6.3f', 'kPa'):>9} "
        f"{_num(apex_m(row, 'apex_predicted'), 1e3, '6.3f', 'mm'):>8} "
        f"{_num(apex_m(row, 'apex_calibrated'), 1e3, '6.3f', 'mm'):>8} "
        f"{_num(apex_m(row, 'apex_measured'), 1e3, '6.3f', 'mm'):>8} "
        f"{_num(apex_m(row, 'error'), 1e3, '+6.3f', 'mm'):>8} "
        f"{_num(calibrated_error_m(row), 1e3, '+6.3f', 'mm'):>8}  {row.get('step_status', '')}"
    )


UNIAXIAL_HEADER = (
    f"{'step':>4} {'sample':>10} {'V set':>8} {'V mon':>8} {'I':>9} {'t off':>9} {'s_t':>10} {'V2/t2':>10}  status"
)
# a cyclic run: one line a step (its last frame): the wave's peak, the run's cycles and time at voltage
CYCLIC_HEADER = (
    f"{'step':>4} {'case':>4} {'wave':>8} {'V peak':>8} {'V mon':>8} {'I':>9} {'p':>9} {'pred':>8} {'meas':>8} "
    f"{'cycles':>8} {'at V':>8}  status"
)


def format_uniaxial_step(row: dict[str, Any]) -> str:
    """One live line for a uniaxial study's row (steps.csv columns of `protocols.uniaxial`)."""
    return (
        f"{row['step']:>4} {str(row.get('sample', ''))[:10]:>10} "
        f"{_num(row.get('voltage_set_v'), 1e-3, '6.2f', 'kV'):>8} "
        f"{_num(row.get('voltage_monitor_v'), 1e-3, '6.2f', 'kV'):>8} "
        f"{_num(row.get('current_a'), 1e6, '6.2f', 'uA'):>9} "
        f"{_num(row.get('thickness_off_m'), 1e6, '6.1f', 'um'):>9} "
        f"{_num(row.get('thickness_strain'), 1.0, '+9.5f', ''):>10} "
        f"{_num(row.get('v2_over_t2_v2_per_m2'), 1e-15, '6.2f', 'e15'):>10}  {row.get('step_status', '')}"
    )


def format_cyclic_step(row: dict[str, Any]) -> str:
    """One live line for a cyclic step (its last frame's row, `protocols.cyclic.row`)."""
    time_s = row.get("time_at_voltage_s")
    return (
        f"{row['step']:>4} {row['case']:>4} {str(row.get('waveform', ''))[:8]:>8} "
        f"{_num(row.get('voltage_peak_v'), 1e-3, '6.2f', 'kV'):>8} "
        f"{_num(row.get('voltage_monitor_v'), 1e-3, '6.2f', 'kV'):>8} "
        f"{_num(row.get('current_a'), 1e6, '6.2f', 'uA'):>9} "
        f"{_num(row.get('pressure_measured_pa') or row.get('pressure_set_pa'), 1e-3, '6.3f', 'kPa'):>9} "
        f"{_num(row.get('apex_predicted_m'), 1e3, '6.3f', 'mm'):>8} "
        f"{_num(row.get('apex_measured_m'), 1e3, '6.3f', 'mm'):>8} "
        f"{row.get('cycles', '-')!s:>8} {_num(time_s, 1.0, '6.1f', 's'):>8}  {row.get('step_status', '')}"
    )


def calibrated_error_m(row: dict[str, Any]) -> float | None:
    """Return measured minus calibrated apex of a row, m (None where either is missing)."""
    measured, calibrated = apex_m(row, "apex_measured"), apex_m(row, "apex_calibrated")
    return None if measured is None or calibrated is None else measured - calibrated


def apex_m(row: dict[str, Any], stem: str) -> float | None:
    """Return an apex column of a row in metres: `<stem>_m`, or an older row's `<stem>_mm`."""
    value = row.get(f"{stem}_m")
    if value is not None and value != "":
        return float(value)
    value = row.get(f"{stem}_mm")
    return None if value is None or value == "" else float(value) * 1e-3


# Event fields the live line leaves to events.jsonl: long (a traceback, each HV-off path's
# read-back) or already said by the detail.
QUIET_FIELDS = ("detail", "error", "traceback", "attempts")


def format_event(kind: str, data: dict[str, Any]) -> str:
    """Return one line for a warning or safety event."""
    detail = data.get("detail") or data.get("error") or ""
    if kind == "case_ended":  # the detail names the step, V_c and the margin already
        skipped = ", ".join(str(i) for i in data.get("skipped_steps") or ())
        return f"!! {kind}: {detail}" + (f" (skipped steps {skipped})" if skipped else "")
    extras = ", ".join(f"{k}={_short(v)}" for k, v in data.items() if k not in QUIET_FIELDS)
    return f"!! {kind}" + (f": {detail}" if detail else "") + (f" ({extras})" if extras else "")


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def end_line(status: str, reason: str, detail: str) -> str:
    """Return the line that says how a run ended, the reason only where it adds to the status."""
    if reason in ("", status):
        return f"run {status}" + (f": {detail}" if detail else "")
    return f"run {status}: {reason}" + (f" ({detail})" if detail else "")


class PlainLive:
    """Plain lines on `stream`: a header, one line per step, warnings, the end; the columns
    are the protocol kind's (`kind`: "balloon", "uniaxial" or "cyclic")."""

    def __init__(self, stream: TextIO | None = None, kind: str = "balloon") -> None:
        self.stream = stream or sys.stdout
        self.header, self.format_step = LAYOUTS.get(kind, LAYOUTS["balloon"])
        self.total_steps = 0
        self.duration_s = 0.0
        self.start_s = 0.0
        self.done = 0

    def _print(self, text: str) -> None:
        self.stream.write(text + "\n")
        self.stream.flush()

    def start(
        self, total_steps: int, duration_s: float, now_s: float, planned_ends_s: list[float] | None = None
    ) -> None:
        """Begin: `total_steps` steps, about `duration_s` of bench time from `now_s`;
        `planned_ends_s`: the planned bench time at the end of each step (for time left)."""
        self.total_steps, self.duration_s, self.start_s = total_steps, duration_s, now_s
        self.planned_ends_s = planned_ends_s
        self._print(f"{total_steps} steps, about {duration_s:.0f} s of bench time")
        self._print(self.header)

    def time_left_s(self, now_s: float) -> float:
        """Return the planned bench time left, s (from the steps done, or the time elapsed)."""
        planned = getattr(self, "planned_ends_s", None)
        if planned and self.done:
            return max(0.0, self.duration_s - planned[min(self.done, len(planned)) - 1])
        return max(0.0, self.duration_s - (now_s - self.start_s))

    def tick(self, now_s: float) -> None:
        """Bench time moved on (plain output shows time only with each step)."""

    def step(self, row: dict[str, Any], now_s: float) -> None:
        """Show one measured step."""
        self.done += 1
        self._print(f"{self.format_step(row)}  [{self.done}/{self.total_steps}, ~{self.time_left_s(now_s):.0f} s left]")

    def event(self, kind: str, data: dict[str, Any], now_s: float) -> None:
        """Show a warning or safety event; a case ended early counts its skipped steps as done."""
        self._print(format_event(kind, data))
        self.done += len(data.get("skipped_steps") or ()) if kind == "case_ended" else 0

    def frame(self, image: Any, measurement: Any) -> None:
        """A step's last frame and what the vision found on it (lines show none)."""

    def stop(self, status: str, reason: str, detail: str) -> None:
        """Show how the run ended ("run completed: all 9 steps measured", "run aborted: leak (...)")."""
        self._print(end_line(status, reason, detail))


class RichLive(PlainLive):
    """A rich progress bar (steps, bench time left) above the scrolling step lines."""

    def __init__(self, stream: TextIO | None = None, kind: str = "balloon") -> None:
        super().__init__(stream, kind)
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        self.console = Console(file=self.stream)
        self.progress = Progress(
            TextColumn("[bold]run"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[left]}"),
            console=self.console,
            transient=False,
        )
        self.task: Any = None

    def _print(self, text: str) -> None:
        self.progress.console.print(text, highlight=False, markup=False)

    def start(
        self, total_steps: int, duration_s: float, now_s: float, planned_ends_s: list[float] | None = None
    ) -> None:
        self.progress.start()
        self.task = self.progress.add_task("run", total=total_steps, left=f"~{duration_s:.0f} s left")
        super().start(total_steps, duration_s, now_s, planned_ends_s)

    def tick(self, now_s: float) -> None:
        if self.task is not None:
            self.progress.update(self.task, left=f"~{self.time_left_s(now_s):.0f} s left (bench time)")

    def step(self, row: dict[str, Any], now_s: float) -> None:
        self.done += 1
        self._print(self.format_step(row))
        self._update(now_s)

    def event(self, kind: str, data: dict[str, Any], now_s: float) -> None:
        super().event(kind, data, now_s)
        self._update(now_s)

    def _update(self, now_s: float) -> None:
        if self.task is not None:
            self.progress.update(
                self.task, completed=self.done, left=f"~{self.time_left_s(now_s):.0f} s left (bench time)"
            )

    def stop(self, status: str, reason: str, detail: str) -> None:
        super().stop(status, reason, detail)
        self.progress.stop()


def make_live(stream: TextIO | None = None, kind: str = "balloon") -> PlainLive:
    """Return a RichLive on a terminal, else a PlainLive, with the columns of the protocol `kind`."""
    stream = stream or sys.stdout
    return RichLive(stream, kind) if stream.isatty() else PlainLive(stream, kind)


# The header and the line of each protocol kind's live table.
LAYOUTS: dict[str, tuple[str, Callable[[dict[str, Any]], str]]] = {
    "balloon": (HEADER, format_step),
    "uniaxial": (UNIAXIAL_HEADER, format_uniaxial_step),
    "cyclic": (CYCLIC_HEADER, format_cyclic_step),
}


def guarded_callback(on_step: Callable[[dict[str, Any]], None] | None) -> Callable[[dict[str, Any]], None] | None:
    """Return `on_step` wrapped so that an exception is logged once and the callback then
    left out: a plotting bug in a notebook must not end a run on a bench."""
    if on_step is None:
        return None
    failed = False

    def call(row: dict[str, Any]) -> None:
        nonlocal failed
        if failed:
            return
        try:
            on_step(row)
        except Exception:
            failed = True
            log.exception("on_step callback failed; it is not called again in this run")

    return call


class LiveGroup:
    """Several live displays as one (the terminal lines, a plot window, a callback)."""

    def __init__(self, *lives: Any) -> None:
        self.lives = [live for live in lives if live is not None]

    def start(self, total_steps: int, duration_s: float, now_s: float, planned_ends_s: Any = None) -> None:
        for live in self.lives:
            live.start(total_steps, duration_s, now_s, planned_ends_s)

    def tick(self, now_s: float) -> None:
        for live in self.lives:
            live.tick(now_s)

    def step(self, row: dict[str, Any], now_s: float) -> None:
        for live in self.lives:
            live.step(row, now_s)

    def event(self, kind: str, data: dict[str, Any], now_s: float) -> None:
        for live in self.lives:
            live.event(kind, data, now_s)

    def frame(self, image: Any, measurement: Any) -> None:
        for live in self.lives:
            if hasattr(live, "frame"):
                live.frame(image, measurement)

    def stop(self, status: str, reason: str, detail: str) -> None:
        for live in self.lives:
            live.stop(status, reason, detail)


class SafeLive:
    """A live display that can never stop a run: the first error it raises switches it off.

    The run's terminal can go away under it (an SSH session dropped, `| head` closing the
    pipe, a plot window's backend failing); writing to it then raises. A display is for
    the operator, the record is the truth: the run goes on, and the close-out still
    finishes the record and makes the bench safe.
    """

    def __init__(self, live: Any) -> None:
        self._live = live
        self.failed = False

    def _call(self, name: str, *args: Any) -> None:
        if self.failed:
            return
        try:
            getattr(self._live, name)(*args)
        except Exception as exc:  # e.g. BrokenPipeError, OSError(EIO) from a closed terminal
            self.failed = True
            log.warning("live display off (%s: %s); the run and its record go on", type(exc).__name__, exc)

    def start(self, total_steps: int, duration_s: float, now_s: float, planned_ends_s: Any = None) -> None:
        self._call("start", total_steps, duration_s, now_s, planned_ends_s)

    def tick(self, now_s: float) -> None:
        self._call("tick", now_s)

    def step(self, row: dict[str, Any], now_s: float) -> None:
        self._call("step", row, now_s)

    def event(self, kind: str, data: dict[str, Any], now_s: float) -> None:
        self._call("event", kind, data, now_s)

    def frame(self, image: Any, measurement: Any) -> None:
        if hasattr(self._live, "frame"):
            self._call("frame", image, measurement)

    def stop(self, status: str, reason: str, detail: str) -> None:
        self._call("stop", status, reason, detail)


def safe_live(live: Any) -> SafeLive | None:
    """Wrap `live` in a SafeLive (None stays None)."""
    return None if live is None or isinstance(live, SafeLive) else SafeLive(live)


# The wall clock of a pre-flight's progress (replaced in tests; a run's lines count bench time).
monotonic = time.monotonic


def duration_text(seconds: float) -> str:
    """Return a wall-clock duration for a person: "8 s", "56 s", "2 min 5 s"."""
    seconds = max(0.0, seconds)
    if seconds < 59.5:
        return f"{seconds:.0f} s"
    minutes, rest = divmod(round(seconds), 60)
    return f"{minutes} min" + (f" {rest} s" if rest else "")


class PlainCheckProgress:
    """A slow pre-flight in plain lines on `stream` (stderr): what and how long, each step, the end."""

    def __init__(self, stream: TextIO | None = None, prefix: str = "pre-flight") -> None:
        self.stream = stream or sys.stderr
        self.prefix = prefix
        self.total = 0
        self.done = 0
        self.share = 0.0
        self.expected_s = 0.0
        self.start_s = 0.0

    def _print(self, text: str) -> None:
        self.stream.write(f"{self.prefix}: {text}\n")
        self.stream.flush()

    def begin(self, what: str, total: int, expected_s: float) -> None:
        """Say what will take long and about how long, before it starts."""
        self.total, self.expected_s, self.start_s = total, expected_s, monotonic()
        self._print(f"{what}: about {duration_text(expected_s)}; each step is shown as it is solved")

    def elapsed_s(self) -> float:
        return monotonic() - self.start_s

    def left_s(self) -> float:
        """The wall time still to go: the estimate's part still to do at the pace so far
        (`share`: the part done, by the estimate; before the first step, the estimate)."""
        if not self.done or not self.share > 0.0:
            return self.expected_s
        return self.elapsed_s() * (1.0 - self.share) / self.share

    def advance(self, done: int, label: str, share: float) -> None:
        """One more step solved: `done` of the total, `label` that step, `share` of the estimate done."""
        self.done, self.share = done, min(1.0, share)
        self._print(
            f"{done}/{self.total} solved ({label}), {duration_text(self.elapsed_s())} so far, "
            f"about {duration_text(self.left_s())} to go"
        )

    def end(self) -> None:
        self._print(f"{self.done} of {self.total} steps solved in {duration_text(self.elapsed_s())}")


class RichCheckProgress(PlainCheckProgress):
    """A slow pre-flight on a terminal: the line that says so, a progress bar, the end line."""

    def __init__(self, stream: TextIO | None = None, prefix: str = "pre-flight") -> None:
        super().__init__(stream, prefix)
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        self.console = Console(file=self.stream)
        self.bar = Progress(
            TextColumn(f"[bold]{prefix}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[note]}"),
            console=self.console,
            transient=True,
        )
        self.task: Any = None

    def _print(self, text: str) -> None:
        self.console.print(f"{self.prefix}: {text}", highlight=False, markup=False, soft_wrap=True)

    def begin(self, what: str, total: int, expected_s: float) -> None:
        super().begin(what, total, expected_s)
        self.bar.start()
        self.task = self.bar.add_task(self.prefix, total=total, note=f"about {duration_text(expected_s)} to go")

    def advance(self, done: int, label: str, share: float) -> None:
        self.done, self.share = done, min(1.0, share)
        self.bar.update(self.task, completed=done, note=f"{label}; about {duration_text(self.left_s())} to go")

    def end(self) -> None:
        self.bar.stop()
        super().end()


def make_check_progress(stream: TextIO | None = None, prefix: str = "pre-flight") -> PlainCheckProgress:
    """Return a RichCheckProgress on a terminal, else a PlainCheckProgress (default: stderr)."""
    stream = stream or sys.stderr
    return RichCheckProgress(stream, prefix) if stream.isatty() else PlainCheckProgress(stream, prefix)
