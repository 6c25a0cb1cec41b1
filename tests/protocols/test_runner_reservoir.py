"""A run below a finite reservoir, on the real simulated bench: the head corrected for the drop."""

from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Any

import pytest

from dea_bench.bench.config import load_bench
from dea_bench.bench.open import open_bench
from dea_bench.core.clock import VirtualClock
from dea_bench.protocols.balloon.loop import run_protocol
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.protocols.preflight import ModelApi
from dea_bench.run.record import Recorder, read_events, read_run, read_steps
from dea_bench.safety.guard import BenchGuard
from membrane_energy import Disc, dome_volume_m3

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

TARGET_PA = 1370.0
TOLERANCE_PA = 20.0  # the protocol's [settling] tolerance (its default)
PROTOCOL = """
name = "reservoir"
model = "neo-hookean"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0kV", "2kV", "3kV"]
dwell = "0.5s"
ramp_rate = "2kV/s"
ramp_step = "500V"
[settling]
settle = "0.5s"
"""
# The watchdog at 50 Hz, not 200: each of its samples advances the plant, and below a
# leaking finite reservoir each advance solves the pressure anew (~3 ms).
BENCH = """
watchdog_rate_hz = 50.0
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
[transducer]
[pressure_head]
{reservoir}
[camera]
width = 640
height = 480
[simulation]
seed = 5
[simulation.camera]
metres_per_pixel = "100um"
{faults}
"""
ONE_CM2 = f'reservoir_diameter = "{math.sqrt(4e-4 / math.pi) * 1e3:.4f}mm"'


@pytest.fixture(scope="module")
def api() -> ModelApi:
    return ModelApi.default()


def run(
    tmp_path: Path,
    api: ModelApi,
    reservoir: str = ONE_CM2,
    faults: str = "",
    dwell: str = "0.5s",
    settling_timeout: str = "120s",
) -> tuple[Any, Path, Any]:
    """Run the protocol on a simulated bench with `reservoir` (lines of its [pressure_head]);
    return (result, run folder, plant)."""
    protocol_text = PROTOCOL.replace('dwell = "0.5s"', f'dwell = "{dwell}"') + f'timeout = "{settling_timeout}"\n'
    (tmp_path / "p.toml").write_text(protocol_text)
    (tmp_path / "bench.toml").write_text(BENCH.format(reservoir=reservoir, faults=faults))
    protocol = load_protocol(tmp_path / "p.toml")
    recorder = Recorder(
        tmp_path / "run",
        protocol_path=tmp_path / "p.toml",
        protocol_text=protocol.text,
        bench_path=tmp_path / "bench.toml",
        bench_text=(tmp_path / "bench.toml").read_text(),
        columns=COLUMNS,
    )
    clock = VirtualClock()
    bench = open_bench(load_bench(tmp_path / "bench.toml"), clock, protocol.membrane(0.016))
    try:
        result = run_protocol(protocol, bench, recorder, clock, threading.Event(), api=api)
    finally:
        bench.close()
    return result, tmp_path / "run", bench.plant


def measured_pa(run_dir: Path) -> dict[float, float]:
    return {float(r["voltage_set_v"]): float(r["pressure_measured_pa"]) for r in read_steps(run_dir)}


def test_the_head_is_corrected_for_the_drop_and_the_record_shows_it(tmp_path: Path, api: ModelApi) -> None:
    result, run_dir, _ = run(tmp_path, api)
    assert result.exit_code == 0, result.detail
    for voltage_v, pressure_pa in measured_pa(run_dir).items():
        assert abs(pressure_pa - TARGET_PA) <= TOLERANCE_PA, (voltage_v, pressure_pa)
    corrected = [e for e in read_events(run_dir) if e["kind"] == "head_corrected"]
    assert {e["at"] for e in corrected} >= {"set", "step 1", "step 2"}  # the first fill, then the sweep
    for event in corrected:
        assert event["pressure_target_pa"] == TARGET_PA
        assert event["pressure_target_pa"] - event["pressure_measured_pa"] > 0.5 * TOLERANCE_PA  # beyond half of it
        assert event["pressure_commanded_pa"] > TARGET_PA  # the head sits above: the dome holds the rest
    assert read_run(run_dir)["calibration"]["pressure_head"]["reservoir_diameter"] == pytest.approx(0.0112838, rel=1e-4)


def test_without_the_steps_correction_the_pressure_falls_by_what_the_dome_draws(
    tmp_path: Path, api: ModelApi, monkeypatch: pytest.MonkeyPatch
) -> None:

    only_at_set = BenchGuard.correct_head

    def correct_only_at_set(self: BenchGuard, *args: Any, at: str, **kwargs: Any) -> None:
        if at == "set":
            only_at_set(self, *args, at=at, **kwargs)

    monkeypatch.setattr(BenchGuard, "correct_head", correct_only_at_set)
    result, run_dir, plant = run(tmp_path, api)
    assert result.exit_code == 0, result.detail
    pressures = measured_pa(run_dir)
    p0_pa, p3_pa = pressures[0.0], pressures[3000.0]
    assert abs(p0_pa - TARGET_PA) <= TOLERANCE_PA  # the first fill was taken up when the case set it
    # The fall 0 -> 3 kV is rho g dV / A, the volumes from the energy minimisation written apart.
    s = plant.settings
    rho_g = s.water_density_kg_m3 * s.gravity_m_s2
    disc = Disc(0.016, 100e-6, 0.8e6)
    dv_m3 = dome_volume_m3(disc, p3_pa, 3000.0, 8e-3, rho_g) - dome_volume_m3(disc, p0_pa, 0.0, 8e-3, rho_g)
    expected_pa = rho_g * dv_m3 / 1e-4
    assert p0_pa - p3_pa == pytest.approx(expected_pa, abs=4.0)  # the transducer's noise is 1 Pa
    assert p0_pa - p3_pa > 1.5 * TOLERANCE_PA  # about 3 %: more than the settling tolerance


def test_a_leak_below_a_finite_reservoir_still_aborts(tmp_path: Path, api: ModelApi) -> None:
    leak = '[[simulation.faults]]\nkind = "leak"\nat_voltage = "1.5kV"\nleak_rate_pa_per_s = 60.0\n'
    result, run_dir, _ = run(tmp_path, api, faults=leak)
    assert (result.status, result.reason) == ("aborted", "leak"), result.detail
    # Caught in the step where it starts (the leak check of the correction's own wait), not
    # chased by corrections through the sweep: only the 0 kV step was measured.
    assert [float(r["voltage_set_v"]) for r in read_steps(run_dir)] == [0.0]
    assert not [e for e in read_events(run_dir) if e["kind"] == "head_corrected" and e["at"] != "set"]


def test_a_slow_leak_is_not_followed_further_than_the_dome_explains(tmp_path: Path, api: ModelApi) -> None:
    # 8 Pa/s from 1.5 kV looks steady (4 Pa a poll); by the 3 kV step it adds ~60 Pa to the
    # ~25 Pa the dome draws from 2 to 3 kV: more than that change of the dome explains (36 Pa
    # and the 20 Pa tolerance).
    leak = '[[simulation.faults]]\nkind = "leak"\nat_voltage = "1.5kV"\nleak_rate_pa_per_s = 8.0\n'
    result, run_dir, _ = run(tmp_path, api, faults=leak, dwell="6s")
    refused = [e for e in read_events(run_dir) if e["kind"] == "head_not_corrected"]
    assert [e["at"] for e in refused] == ["step 2"], refused
    assert "this step's change of the dome" in refused[0]["detail"]
    # Left to the leak check, which aborts in the 3 kV dwell (a 2 -> 3 kV correction of
    # +83 Pa would have held it off until the end of the run).
    assert (result.status, result.reason) == ("aborted", "leak"), result.detail


def test_without_a_reservoir_diameter_the_head_is_never_moved_again(tmp_path: Path, api: ModelApi) -> None:
    result, run_dir, _ = run(tmp_path, api, reservoir="")
    assert result.exit_code == 0, result.detail
    kinds = {e["kind"] for e in read_events(run_dir)}
    assert "head_corrected" not in kinds and "head_not_corrected" not in kinds


def test_a_head_the_reservoir_needs_outside_the_heads_range_is_not_settled(tmp_path: Path, api: ModelApi) -> None:
    # The dome's first fill needs ~1690 Pa of head for 1370 Pa at the membrane; the head may give 1500.
    result, run_dir, _ = run(tmp_path, api, reservoir=ONE_CM2 + "\nmax_pressure_pa = 1500", settling_timeout="5s")
    assert (result.status, result.reason) == ("aborted", "pressure_not_settled"), result.detail
    refused = [e for e in read_events(run_dir) if e["kind"] == "head_not_corrected"]
    assert [e["at"] for e in refused] == ["set"] and "outside the head's range" in refused[0]["detail"]
