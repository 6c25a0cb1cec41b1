"""A dry-run lifetime study: ten simulated specimens, each a cyclic run (a 2.5 kV hold) on the
built-in bench with a stochastic lifetime ([simulation.lifetime], one seed a specimen);
`dea-bench lifetime` over the ten run folders recovers the simulator's Weibull shape and
scale (at the true field the plant applied) within its confidence intervals."""

from __future__ import annotations

from pathlib import Path

import pytest

from dea_bench import session
from dea_bench.analysis.weibull import fit_weibull
from dea_bench.bench.config import simulated_bench_config
from dea_bench.bench.open import open_bench
from dea_bench.cli import main
from dea_bench.core.clock import VirtualClock
from dea_bench.model import Membrane
from dea_bench.protocols.lifetime import lifetime_table
from dea_bench.simulators.config import LifetimeConfig
from dea_bench.simulators.lifetime import LifetimeLaw
from dea_bench.simulators.plant import true_state

pytestmark = [pytest.mark.e2e, pytest.mark.slow]  # ten dry runs

LEVEL_V, PRESSURE_PA, HOLD_S = 2500.0, 1370.0, 30.0
# The law at 40 V/um; at the hold's true field (~35 V/um) its scale is ~19 s, against a 30 s
# hold (short lives keep ten runs' bench time, and the suite, short: the CPU goes with the
# bench time; the statistics are the ratio's: about nine of ten fail within the hold).
LAW = LifetimeConfig(shape=2.0, scale=6.0, reference_field=40e6, exponent=8.0)
PROTOCOL = f"""kind = "cyclic"
name = "lifetime-hold"
pressure = "{PRESSURE_PA}Pa"
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.80MPa"
[[steps]]
waveform = "dc"
level = "{LEVEL_V}V"
duration = "{HOLD_S}s"
frame_interval = "6s"
"""


def specimen_bench(seed: int):
    base = simulated_bench_config()
    assert base.simulation is not None
    return base.model_copy(update={"simulation": base.simulation.model_copy(update={"seed": seed, "lifetime": LAW})})


def true_scale_s() -> float:
    """The simulator's Weibull scale at the field its plant applies in the hold, s."""
    membrane = Membrane(0.016, 100e-6, 0.8e6)
    bench = open_bench(specimen_bench(0), VirtualClock(), membrane)
    try:
        water = bench.plant.settings.water_column
    finally:
        bench.close()
    state = true_state(membrane, PRESSURE_PA, LEVEL_V, water_column=water)
    field_v_per_m = LEVEL_V * state.area_stretch / membrane.thickness_m
    return LifetimeLaw(LAW.shape, LAW.scale, LAW.reference_field, LAW.exponent).scale_at(field_v_per_m)


def test_ten_simulated_specimens_recover_the_simulated_weibull(tmp_path: Path, capsys) -> None:
    protocol = tmp_path / "lifetime-hold.toml"
    protocol.write_text(PROTOCOL, encoding="utf-8")
    runs = tmp_path / "runs"
    for seed in range(10):
        outcome = session.execute_run(protocol, specimen_bench(100 + seed), runs / f"specimen-{seed:02d}")
        assert not isinstance(outcome, session.Refused), outcome
        assert outcome.reason in ("breakdown", "completed"), outcome.result
    assert main(["lifetime", str(runs), "--plot", str(tmp_path / "weibull.png")]) == 0
    printed = capsys.readouterr().out
    assert "Weibull fit" in printed and (tmp_path / "weibull.png").exists()
    rows, problems = lifetime_table([runs])
    assert not problems and len(rows) == 10
    fit = fit_weibull([r.time_s for r in rows], [r.failed for r in rows])
    failed = sum(r.failed for r in rows)
    assert 6 <= failed <= 10  # most fail within the hold, a few survive it (censored)
    assert all(r.time_source == "run.json time_at_voltage_s" for r in rows)
    assert fit.shape_ci[0] <= LAW.shape <= fit.shape_ci[1]
    truth_s = true_scale_s()
    assert fit.scale_ci[0] <= truth_s <= fit.scale_ci[1], (fit, truth_s)
