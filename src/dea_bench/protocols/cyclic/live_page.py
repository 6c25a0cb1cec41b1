"""The cyclic kind's panel on the live page (`dea-bench run --view`, dea_bench.run.live_page):
the apex of every recorded frame against bench time, with the prediction at the frame's
expected output and the output itself on a second axis (a wave's frames at their phases, a
creep hold's drift)."""

from __future__ import annotations

from typing import Any

import numpy as np

from dea_bench.run.live_page import LivePanel, column, kv, mm
from dea_bench.vision.overlay import draw_overlay


def draw(ax: Any, rows: list[dict[str, str]]) -> None:
    """The apex (mm) against bench time (s); the expected output (kV) on the right."""
    t = column(rows, "time_s")
    measured = column(rows, "apex_measured_m") * 1e3
    sigma = column(rows, "apex_uncertainty_m") * 1e3
    ax.errorbar(t, measured, yerr=np.nan_to_num(sigma), fmt="o", ms=3, label="measured")
    ax.plot(t, column(rows, "apex_predicted_m") * 1e3, ".", color="0.3", ms=3, label="predicted")
    ax.set_xlabel("bench time (s)")
    ax.set_ylabel("apex (mm)")
    volts = ax.twinx()
    volts.plot(t, column(rows, "voltage_set_v") / 1e3, "+", color="tab:red", ms=4, label="output expected")
    volts.set_ylabel("HV at the frame (kV)")
    handles = ax.get_legend_handles_labels()[0] + volts.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="upper left", fontsize=8)


def describe(row: dict[str, Any]) -> str:
    """The last step in one line: its waveform, the cycles and time at voltage so far."""
    frequency = row.get("frequency_hz")
    wave = f"{row.get('waveform')} at {float(frequency):g} Hz" if frequency not in (None, "") else "DC hold"
    return (
        f"last step {row.get('step')} ({wave}, peak {kv(row.get('voltage_peak_v'))}): apex measured "
        f"{mm(row.get('apex_measured_m'))}, predicted {mm(row.get('apex_predicted_m'))}; "
        f"{row.get('cycles')} cycles, {float(row.get('time_at_voltage_s') or 0.0):.1f} s at voltage; "
        f"{row.get('step_status', '')}"
    )


PANEL = LivePanel("apex against time", draw, describe, draw_overlay)
