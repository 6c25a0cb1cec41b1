"""The live plot of a run (`dea-bench run --plot`): a matplotlib window that follows the rows.

Apex measured (markers), predicted (solid line) and, once a case is calibrated, predicted
with the fitted modulus (dashed) against the variable the protocol sweeps (voltage, pipe
radius or pressure; the same choice and colours as the report), one colour per case,
updated as each row is recorded; an abort is marked where the run stopped. It is a live
display (start, tick, step, event, stop), so the runner drives it beside the terminal
lines. Without a display (no DISPLAY on Linux, or no interactive matplotlib backend)
`open_live_plot` says so and returns None, and the run goes on.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from dea_bench.protocols.balloon.rundata import SweepAxis, choose_axis
from dea_bench.run.live import apex_m

log = logging.getLogger(__name__)

# Interactive backends to try when the default one cannot open a window.
BACKENDS = ("TkAgg", "QtAgg", "GTK4Agg", "GTK3Agg", "MacOSX")
NON_INTERACTIVE = ("agg", "pdf", "ps", "svg", "pgf", "cairo", "template")
PAUSE_S = 0.001  # lets the GUI draw; wall time, not bench time


def display_problem() -> str | None:
    """Return why no plot window can be opened here, or None if one can."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd")) and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return "no display (DISPLAY is not set)"
    import matplotlib
    import matplotlib.pyplot as plt

    if matplotlib.get_backend().lower() not in NON_INTERACTIVE:
        return None
    for name in BACKENDS:
        try:
            plt.switch_backend(name)
        except (ImportError, RuntimeError, ValueError):
            continue
        return None
    return f"no interactive matplotlib backend ({', '.join(BACKENDS)} unavailable: install tkinter or PyQt)"


def axis_for_protocol(protocol: Any) -> SweepAxis:
    """Return the variable the protocol's steps sweep (as the report will plot it)."""
    steps = protocol.steps()
    columns = {
        "voltage_set_v": np.array([s.voltage_v for s in steps], dtype=float),
        "radius_m": np.array([s.radius_m for s in steps], dtype=float),
        "pressure_set_pa": np.array([s.pressure_pa for s in steps], dtype=float),
        "step": np.array([s.index for s in steps], dtype=float),
    }
    return choose_axis(columns)


class LivePlot:
    """A window with apex measured and predicted against the swept variable, row by row.

    `on_draw(figure)` is called after each redraw (a test takes its screenshot there).
    The window stays open after the run; `wait_closed()` blocks until the user closes it
    (the command line calls it once the bench is closed and the record finished).
    """

    def __init__(
        self,
        axis: SweepAxis,
        title: str,
        *,
        on_draw: Callable[[Any], None] | None = None,
    ) -> None:
        self.axis = axis
        self.title = title
        self.on_draw = on_draw
        self.fig: Any = None
        self.ax: Any = None
        self.series: dict[str, tuple[Any, Any, Any, list[tuple[float, float, float, float]]]] = {}
        self.last_x: float | None = None

    @classmethod
    def for_protocol(cls, protocol: Any, **kwargs: Any) -> LivePlot:
        """Return a LivePlot for `protocol`'s swept variable, titled with its name."""
        return cls(
            axis_for_protocol(protocol), f"{protocol.name}: apex against {axis_for_protocol(protocol).name}", **kwargs
        )

    # ---- the live-display interface ------------------------------------------------
    def start(self, total_steps: int, duration_s: float, now_s: float, planned_ends_s: Any = None) -> None:
        """Open the window (empty axes, labelled)."""
        import matplotlib.pyplot as plt

        plt.ion()
        self.fig, self.ax = plt.subplots(figsize=(8.0, 5.0))
        self.ax.set(
            xlabel=self.axis.label, ylabel="apex deflection (mm)", title=f"{self.title}\n0 of {total_steps} steps"
        )
        self.ax.grid(alpha=0.3)
        self.total_steps = total_steps
        self.done = 0
        self.fig.tight_layout()
        plt.show(block=False)
        self._draw()

    def tick(self, now_s: float) -> None:
        """Keep the window responsive during a long dwell."""
        if self.fig is not None:
            self.fig.canvas.flush_events()

    def step(self, row: dict[str, Any], now_s: float) -> None:
        """Add one row's measured and predicted apex, rescale, redraw."""
        if self.fig is None:
            return
        self.done += 1
        x = _float(row.get(self.axis.column))
        if x is None:
            return
        self.last_x = x
        key = str(row.get("case", 0)) if self.axis.name in ("voltage", "step") else "all"
        lines = self.series.get(key)
        if lines is None:
            colour = f"C{len(self.series) % 10}"
            label = _case_label(row) if self.axis.name in ("voltage", "step") else "measured"
            measured = self.ax.plot([], [], "o", ms=6, color=colour, label=f"measured, {label}", zorder=3)[0]
            predicted = self.ax.plot([], [], "-", lw=1.6, color=colour, label="predicted", zorder=2)[0]
            calibrated = self.ax.plot([], [], "--", lw=1.3, color=colour, label="predicted, calibrated E", zorder=2)[0]
            lines = (measured, predicted, calibrated, [])
            self.series[key] = lines
            self.ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9, frameon=False)
        measured_line, predicted_line, calibrated_line, points = lines
        points.append(
            (
                x,
                _nan(apex_m(row, "apex_measured")),
                _nan(apex_m(row, "apex_predicted")),
                _nan(apex_m(row, "apex_calibrated")),
            )
        )
        xs = np.array([p[0] for p in points]) * self.axis.scale
        measured_line.set_data(xs, np.array([p[1] for p in points]) * 1e3)
        order = np.argsort(xs, kind="stable")
        predicted_line.set_data(xs[order], (np.array([p[2] for p in points]) * 1e3)[order])
        calibrated_line.set_data(xs[order], (np.array([p[3] for p in points]) * 1e3)[order])
        self.ax.relim()
        self.ax.autoscale_view()
        self.ax.set_title(f"{self.title}\n{self.done} of {self.total_steps} steps")
        self._draw()

    def event(self, kind: str, data: dict[str, Any], now_s: float) -> None:
        """Safety events show at the end, with the run's status."""

    def stop(self, status: str, reason: str, detail: str) -> None:
        """Say how the run ended and mark an abort where it happened (never blocks: the
        runner calls this while it finishes the record)."""
        if self.fig is None:
            return
        ended = status if reason in ("", status) else f"{status}: {reason}"
        if status != "completed" and self.last_x is not None:
            self.ax.axvline(self.last_x * self.axis.scale, color="tab:red", ls="--", lw=1.4, label=f"stopped: {ended}")
            self.ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=9, frameon=False)
        self.ax.set_title(f"{self.title}\n{self.done} of {self.total_steps} steps, {ended}")
        self._draw()

    def wait_closed(self) -> None:
        """Block until the user closes the window (after the run: the bench is closed by then)."""
        if self.fig is None:
            return
        import matplotlib.pyplot as plt

        plt.ioff()
        plt.show(block=True)

    def _draw(self) -> None:
        import matplotlib.pyplot as plt

        self.fig.tight_layout()
        self.fig.canvas.draw_idle()
        plt.pause(PAUSE_S)
        if self.on_draw is not None:
            self.on_draw(self.fig)


def open_live_plot(protocol: Any, **kwargs: Any) -> LivePlot | None:
    """Return a LivePlot for `protocol`, or None (with a warning saying why) without a display."""
    problem = display_problem()
    if problem is not None:
        log.warning("--plot: %s; running without the plot window", problem)
        return None
    return LivePlot.for_protocol(protocol, **kwargs)


def _case_label(row: dict[str, Any]) -> str:
    radius, pressure = _float(row.get("radius_m")), _float(row.get("pressure_set_pa"))
    if radius is None or pressure is None:
        return f"case {row.get('case')}"
    return f"a = {radius * 1e3:g} mm, p = {pressure / 1e3:g} kPa"


def _float(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if np.isfinite(number) else None


def _nan(value: float | None) -> float:
    return float("nan") if value is None else value
