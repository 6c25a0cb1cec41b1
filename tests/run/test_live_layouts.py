"""Each protocol kind's live table shows its own columns (dea_bench.run.live.LAYOUTS), and the
uniaxial steps.csv keeps the rule every record keeps: SI with the unit in the name."""

from __future__ import annotations

import io

from dea_bench.protocols.cyclic.row import COLUMNS as CYCLIC_COLUMNS
from dea_bench.protocols.uniaxial.loop import COLUMNS as UNIAXIAL_COLUMNS
from dea_bench.run.live import CYCLIC_HEADER, UNIAXIAL_HEADER, PlainLive

# names that are counts, indexes, ratios or text: no unit to carry
UNITLESS = {"step", "case", "sample", "repeat", "thickness_strain", "thickness_strain_uncertainty"}
UNITLESS |= {"quality", "step_status", "frame"}
SUFFIXES = ("_s", "_v", "_a", "_m", "_px", "_v2_per_m2")


def test_the_uniaxial_record_is_si_with_the_unit_in_every_name():
    for name in UNIAXIAL_COLUMNS:
        assert name in UNITLESS or name.endswith(SUFFIXES), name
    assert not any(name.endswith(("_um", "_mm", "_kv", "_ua")) for name in UNIAXIAL_COLUMNS)


def test_a_uniaxial_live_line_shows_the_strip_not_balloon_columns():
    out = io.StringIO()
    live = PlainLive(out, kind="uniaxial")
    live.start(2, 10.0, 0.0)
    row = dict.fromkeys(UNIAXIAL_COLUMNS)
    row.update(step=0, sample="t80um-1", voltage_set_v=2000.0, voltage_monitor_v=1995.0, current_a=1e-7)
    row.update(thickness_off_m=79.2e-6, thickness_strain=-0.0123, v2_over_t2_v2_per_m2=6.4e14, step_status="ok")
    live.step(row, 1.0)
    lines = out.getvalue().splitlines()
    assert UNIAXIAL_HEADER in lines and "pred" not in lines[1]
    assert "t80um-1" in lines[-1] and "79.2um" in lines[-1] and "-0.01230" in lines[-1]


def test_a_cyclic_live_line_shows_the_wave_and_its_counts():
    out = io.StringIO()
    live = PlainLive(out, kind="cyclic")
    live.start(1, 10.0, 0.0)
    row = dict.fromkeys(CYCLIC_COLUMNS)
    row.update(step=0, case=0, waveform="square", voltage_peak_v=2000.0, cycles=20, time_at_voltage_s=6.4)
    row.update(apex_measured_m=7.44e-3, apex_predicted_m=7.43e-3, pressure_set_pa=1370.0, step_status="ok")
    live.step(row, 1.0)
    text = out.getvalue()
    assert CYCLIC_HEADER in text and "square" in text and "2.00kV" in text and "6.4s" in text
