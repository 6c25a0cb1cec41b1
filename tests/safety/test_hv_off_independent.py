"""The two HV-off paths share no VISA library instance or session pool (issue 27).

The generator path (the step loop's generator and meter sessions) is on pyvisa's shared
ResourceManager; the interlock path (the relay and the meter session that verifies it)
and the watchdog's sessions are on a ResourceManager of their own
(`transport.SAFETY_POOL`). Each test breaks one of them at 2 kV on the simulated bench
and reads the plant's true output: the other path removes the HV, and verifies it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import pyvisa

from dea_bench.bench.config import load_bench
from dea_bench.bench.open import open_bench
from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import InstrumentError
from dea_bench.drivers.transport import SAFETY_POOL, resource_manager
from dea_bench.protocols.balloon.loop import run_protocol
from dea_bench.protocols.balloon.protocol import load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.protocols.preflight import ModelApi
from dea_bench.run.record import Recorder, read_events, read_run
from sim_helpers import quick_protocol

PROTOCOL = quick_protocol("independent-paths", '"1kV", "2kV", "2.5kV"')

BENCH = """
[function_generator]
timeout_s = "0.2s"
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
timeout_s = "0.2s"
[interlock]
timeout_s = "0.2s"
[pressure_head]
timeout_s = "0.2s"
[transducer]
timeout_s = "0.2s"
[camera]
width = 640
height = 480
[simulation]
seed = 5
[simulation.camera]
metres_per_pixel = "100um"
"""
THRESHOLD_V = 30.0  # the bench default hv_off_threshold_v


def close_shared_manager() -> None:
    """What any code in the process can do: close pyvisa's shared pyvisa-py ResourceManager."""
    pyvisa.ResourceManager("@py").close()


def close_safety_pool() -> None:
    """Close the safety pool's ResourceManager: the interlock and the watchdog's sessions."""
    resource_manager("@py", SAFETY_POOL).close()


@pytest.fixture(scope="module")
def api() -> ModelApi:
    return ModelApi.default()


def run_breaking_at_2kv(
    tmp_path: Path, api: ModelApi, breaker: Callable[[], None], bench_text: str = BENCH
) -> tuple[Any, dict, Path]:
    """Run to 2 kV, call `breaker` from the step's callback with the HV at 2 kV; return
    (result, the plant's true state after the run, the run folder)."""
    (tmp_path / "p.toml").write_text(PROTOCOL)
    (tmp_path / "bench.toml").write_text(bench_text)
    protocol = load_protocol(tmp_path / "p.toml")
    clock = VirtualClock()
    bench = open_bench(load_bench(tmp_path / "bench.toml"), clock, protocol.membrane(0.016))
    plant = bench.plant
    assert plant is not None
    broken_at: list[float] = []

    def on_step(row: dict[str, Any]) -> None:
        if row["voltage_set_v"] >= 2000.0 and not broken_at:
            broken_at.append(plant.hv_output_v)
            breaker()

    run_dir = tmp_path / "run"
    recorder = Recorder(
        run_dir,
        protocol_path=tmp_path / "p.toml",
        protocol_text=protocol.text,
        bench_path=None,
        bench_text=None,
        columns=COLUMNS,
    )
    try:
        result = run_protocol(protocol, bench, recorder, clock, threading.Event(), api=api, on_step=on_step)
        clock.sleep(0.5)  # a live output would show itself: 2 kV slews down in 0.2 s
        end = {
            "hv_v": plant.hv_output_v,
            "generator_on": plant.hv_output_enabled,
            "interlock_closed": plant.interlock_closed,
            "broken_at_v": broken_at[0] if broken_at else None,
        }
    finally:
        bench.close()
    return result, end, run_dir


def test_closing_the_shared_resource_manager_at_2kv_the_interlock_path_removes_the_hv_verified(
    tmp_path: Path, api: ModelApi
) -> None:
    result, end, run_dir = run_breaking_at_2kv(tmp_path, api, close_shared_manager)
    assert end["broken_at_v"] is not None and end["broken_at_v"] > 1900.0  # broken with 2 kV on
    assert end["hv_v"] <= THRESHOLD_V and not end["interlock_closed"], end  # truly off, by the relay
    info = read_run(run_dir)
    assert info["hv_off"]["verified"] and info["hv_off"]["path"] == "interlock", info["hv_off"]
    assert result.hv_off_verified and result.status in ("aborted", "failed") and result.exit_code != 0
    assert info["status"] != "running" and info["reason"] != "hv_off_unverified"


def test_closing_the_safety_pool_at_2kv_the_generator_path_removes_the_hv_verified(
    tmp_path: Path, api: ModelApi
) -> None:
    result, end, run_dir = run_breaking_at_2kv(tmp_path, api, close_safety_pool)
    assert end["broken_at_v"] is not None and end["broken_at_v"] > 1900.0
    assert end["hv_v"] <= THRESHOLD_V and not end["generator_on"], end  # truly off, by the generator
    info = read_run(run_dir)
    assert info["hv_off"]["verified"] and info["hv_off"]["path"] == "generator", info["hv_off"]
    assert result.hv_off_verified and result.exit_code != 0
    kinds = [e["kind"] for e in read_events(run_dir)]
    assert "hv_off" in kinds


def test_the_watchdogs_trip_removes_the_hv_with_the_shared_resource_manager_closed(tmp_path: Path) -> None:
    """The watchdog's own generator session is on the safety pool: its trip still reaches the
    generator after the step loop's ResourceManager is closed."""
    clock = VirtualClock()
    bench = open_bench(load_bench(None), clock)
    plant = bench.plant
    assert plant is not None
    sessions = bench.open_watchdog()
    assert sessions is not None
    try:
        bench.amplifier.enable()
        bench.amplifier.set_voltage_v(2000.0)
        clock.sleep(2.5)
        assert plant.hv_output_v > 1900.0
        close_shared_manager()
        with pytest.raises(InstrumentError):
            bench.generator.output_enabled()  # the step loop's session is gone
        how = sessions.trip()
        clock.sleep(0.5)
        assert "generator output reads off" in how
        assert plant.hv_output_v <= THRESHOLD_V and not plant.hv_output_enabled
    finally:
        sessions.close()
        bench.make_safe()
        bench.close()


def test_the_shared_and_the_safety_managers_are_separate_libraries() -> None:
    shared = pyvisa.ResourceManager("@py")
    safety = resource_manager("@py", SAFETY_POOL)
    assert shared is not safety and shared.visalib is not safety.visalib
    assert pyvisa.ResourceManager("@py") is shared  # pyvisa's cache still hands out the shared one


def test_without_an_interlock_the_watchdogs_sessions_switch_the_hv_off_when_the_shared_manager_is_closed(
    tmp_path: Path, api: ModelApi
) -> None:
    """No relay: the generator path is the bench's only one, and it is gone with the shared
    manager. The watchdog's own generator session (the safety pool) still switches the HV
    off; the record says so, and honestly `hv_off_unverified` (the voltage monitor that would
    verify it was on the closed manager too): exit 1."""
    no_relay = BENCH.replace('[interlock]\ntimeout_s = "0.2s"\n', "")
    assert no_relay != BENCH
    result, end, run_dir = run_breaking_at_2kv(tmp_path, api, close_shared_manager, no_relay)
    assert end["broken_at_v"] is not None and end["broken_at_v"] > 1900.0
    assert end["hv_v"] <= THRESHOLD_V and not end["generator_on"], end  # truly off, by the watchdog's session
    events = read_events(run_dir)
    switched = [e for e in events if e["kind"] == "watchdog_hv_off"]
    assert switched and "generator output reads off (watchdog session)" in switched[0]["how"]
    info = read_run(run_dir)
    assert (info["status"], info["reason"], result.exit_code) == ("failed", "hv_off_unverified", 1)


def test_without_an_interlock_closing_the_safety_pool_at_2kv_the_generator_path_removes_the_hv_verified(
    tmp_path: Path, api: ModelApi
) -> None:
    """Nothing of the step loop's needs the safety pool here, so only the watchdog's own check of
    its HV-off sessions (once a second) notices: watchdog_lost, and the generator path removes the HV."""
    no_relay = BENCH.replace('[interlock]\ntimeout_s = "0.2s"\n', "")
    result, end, run_dir = run_breaking_at_2kv(tmp_path, api, close_safety_pool, no_relay)
    assert end["broken_at_v"] is not None and end["broken_at_v"] > 1900.0
    assert end["hv_v"] <= THRESHOLD_V and not end["generator_on"], end
    info = read_run(run_dir)
    assert info["hv_off"]["verified"] and info["hv_off"]["path"] == "generator", info["hv_off"]
    # The watchdog's HV-off session died with its pool: found within a second, not at a trip.
    assert (result.status, result.reason, result.exit_code) == ("aborted", "watchdog_lost", 3), result.detail
    assert "HV-off session does not answer" in result.detail
