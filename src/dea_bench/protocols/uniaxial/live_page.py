"""The uniaxial kind's panel on the live page (`dea-bench run --view`, dea_bench.run.live_page):
each strip's thickness strain against (V/t)^2 with its error bars, the points the modulus
fit will use, one colour per sample."""

from __future__ import annotations

from typing import Any

import numpy as np

from dea_bench.run.live_page import LivePanel, column, kv


def draw(ax: Any, rows: list[dict[str, str]]) -> None:
    """The thickness strain against (V/t)^2 (V^2/um^2), sample by sample."""
    x = column(rows, "v2_over_t2_v2_per_m2") / 1e12
    strain = column(rows, "thickness_strain")
    sigma = column(rows, "thickness_strain_uncertainty")
    samples = [str(r.get("sample", "")) for r in rows]
    for name in dict.fromkeys(samples):
        keep = np.array([s == name for s in samples])
        ax.errorbar(x[keep], strain[keep], yerr=np.nan_to_num(sigma[keep]), fmt="o", ms=4, label=name or "sample")
    ax.set_xlabel("(V/t)^2 (V^2/um^2)")
    ax.set_ylabel("thickness strain")
    ax.legend(fontsize=8)


def describe(row: dict[str, Any]) -> str:
    """The last step in one line."""
    strain = row.get("thickness_strain")
    shown = "-" if strain in (None, "") else f"{float(strain):.4f}"
    return (
        f"last step {row.get('step')}: sample {row.get('sample')}, repeat {row.get('repeat')}, V set "
        f"{kv(row.get('voltage_set_v'))}, monitor {kv(row.get('voltage_monitor_v'))}, thickness strain "
        f"{shown}, {row.get('quality', '')}, {row.get('step_status', '')}"
    )


PANEL = LivePanel("thickness strain against (V/t)^2", draw, describe)
