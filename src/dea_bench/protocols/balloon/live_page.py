"""The balloon kind's panel on the live page (`dea-bench run --view`, dea_bench.run.live_page):
the apex against the swept voltage, measured with its error bars, the prediction, its band
and the calibrated prediction."""

from __future__ import annotations

from typing import Any

import numpy as np

from dea_bench.run.live_page import LivePanel, column, kv, mm
from dea_bench.vision.overlay import draw_overlay


def draw(ax: Any, rows: list[dict[str, str]]) -> None:
    """The apex (mm) against the voltage set (kV), from the recorded rows."""
    v = column(rows, "voltage_set_v") / 1e3
    measured = column(rows, "apex_measured_m") * 1e3
    sigma = column(rows, "apex_uncertainty_m") * 1e3
    ax.errorbar(v, measured, yerr=np.nan_to_num(sigma), fmt="o", ms=4, label="measured")
    ax.plot(v, column(rows, "apex_predicted_m") * 1e3, "-", color="0.3", label="predicted")
    low, high = column(rows, "apex_predicted_low_m"), column(rows, "apex_predicted_high_m")
    if np.isfinite(low).any():
        ax.fill_between(v, low * 1e3, high * 1e3, color="0.8", label="band")
    calibrated = column(rows, "apex_calibrated_m")
    if np.isfinite(calibrated).any():
        ax.plot(v, calibrated * 1e3, "--", color="tab:blue", label="calibrated")
    ax.set_xlabel("voltage set (kV)")
    ax.set_ylabel("apex (mm)")
    ax.legend(fontsize=8)


def describe(row: dict[str, Any]) -> str:
    """The last step in one line."""
    return (
        f"last step {row.get('step')}: V set {kv(row.get('voltage_set_v'))}, monitor "
        f"{kv(row.get('voltage_monitor_v'))}, apex measured {mm(row.get('apex_measured_m'))}, "
        f"predicted {mm(row.get('apex_predicted_m'))}, {row.get('step_status', '')}"
    )


PANEL = LivePanel("apex against voltage", draw, describe, draw_overlay)
