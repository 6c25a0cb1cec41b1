"""`dea-bench benchmark runner`: how fast a dry run is, and how fast a fault turns HV off.

1. The dry run of protocols/paper-fig7-voltage-sweep.toml on the built-in simulated
   bench, through the real stack (drivers -> pyvisa/pyserial -> simulators on loopback,
   rendered frames -> vision), on the virtual clock: its wall time, the bench time it
   represents, their ratio (speedup) and the wall time per step.
2. A breakdown at 1 kV on the same bench: the bench time and wall time from the fault
   to the generator's output off (the runner's reaction), and the bench time until the
   simulated amplifier's true output is below 1 V (its slew included).
"""

from __future__ import annotations

import io
import json
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from dea_bench.bench import load_bench, open_bench, simulated_bench_config
from dea_bench.clock import VirtualClock
from dea_bench.live import PlainLive
from dea_bench.preflight import preflight
from dea_bench.protocol import Protocol, load_protocol
from dea_bench.record import Recorder
from dea_bench.runner import run_protocol
from dea_bench.simulators.config import FaultSpec, SimulationConfig

REPO = Path(__file__).resolve().parents[3]
PROTOCOL = REPO / "protocols" / "paper-fig7-voltage-sweep.toml"
FAULT_AT_V = 1000.0
ZERO_BELOW_V = 1.0


def _recorder(folder: Path, protocol: Protocol) -> Recorder:
    return Recorder(folder, protocol_path=protocol.path, protocol_text=protocol.text, bench_path=None, bench_text=None)


def dry_run(protocol: Protocol, folder: Path) -> dict[str, Any]:
    """Run `protocol` on the built-in simulated bench; return its timings."""
    config = load_bench(None)
    _, problems = preflight(protocol, config)
    clock = VirtualClock()
    wall0 = time.perf_counter()
    bench = open_bench(config, clock, protocol.membrane(protocol.cases()[0].radius_m))
    open_s = time.perf_counter() - wall0
    bench0 = clock.now()
    try:
        # force: a simulated bench only; the pre-flight's verdict is reported beside the figures.
        result = run_protocol(
            protocol,
            bench,
            _recorder(folder, protocol),
            clock,
            threading.Event(),
            live=PlainLive(io.StringIO()),
            force=True,
        )
    finally:
        bench.close()
    wall_s = time.perf_counter() - wall0
    bench_s = clock.now() - bench0
    steps = max(result.steps_completed, 1)
    return {
        "protocol": str(protocol.path.name),
        "preflight_problems": len(problems),
        "status": result.status,
        "reason": result.reason,
        "steps": result.steps_completed,
        "steps_planned": result.steps_planned,
        "wall_s": wall_s,
        "open_s": open_s,
        "bench_s": bench_s,
        "speedup": bench_s / wall_s,
        "per_step_wall_s": (wall_s - open_s) / steps,
    }


def fault_latency(protocol: Protocol, folder: Path) -> dict[str, Any]:
    """Break the membrane down at FAULT_AT_V; time the runner's HV-off and the HV decay."""
    base = simulated_bench_config()
    simulation = SimulationConfig(faults=[FaultSpec(kind="breakdown", at_voltage=FAULT_AT_V)])
    config = base.model_copy(update={"simulation": simulation})
    clock = VirtualClock()
    bench = open_bench(config, clock, protocol.membrane(protocol.cases()[0].radius_m))
    plant = bench.plant
    marks: dict[str, tuple[float, float]] = {}

    def watch_fault(t_from: float, t_to: float) -> None:
        if "fault" not in marks and plant.faults.fired:
            marks["fault"] = (plant.faults.fired[0][0], time.perf_counter())

    clock.add_listener(watch_fault)
    set_generator = plant.set_generator

    def watch_output(level_v: float, output_on: bool, load_ohm: float) -> None:
        set_generator(level_v, output_on, load_ohm)
        if "fault" in marks and "off" not in marks and not output_on:
            marks["off"] = (clock.now(), time.perf_counter())

    plant.set_generator = watch_output  # the simulated generator calls it on every change
    try:
        result = run_protocol(protocol, bench, _recorder(folder, protocol), clock, threading.Event(), force=True)
        # After the run, let bench time pass in 1 ms steps until the true output has decayed.
        decay_s = 0.0
        while plant.hv_output_v >= ZERO_BELOW_V and decay_s < 10.0:
            clock.sleep(1e-3)
            decay_s += 1e-3
        zero_bench_s = clock.now()
    finally:
        bench.close()
    if "fault" not in marks or "off" not in marks:
        raise RuntimeError(f"the breakdown did not fire or HV never went off (run {result.status}: {result.reason})")
    fault_bench_s, fault_wall_s = marks["fault"]
    off_bench_s, off_wall_s = marks["off"]
    return {
        "fault_reason": result.reason,
        "fault_at_v": FAULT_AT_V,
        "fault_to_off_bench_s": off_bench_s - fault_bench_s,
        "fault_to_off_wall_s": off_wall_s - fault_wall_s,
        "fault_to_zero_s": zero_bench_s - fault_bench_s,
    }


def main(json_output: bool, out_dir: Path) -> int:
    """Run both measurements; print a table (or JSON with --json)."""
    protocol = load_protocol(PROTOCOL)
    with tempfile.TemporaryDirectory(prefix="dea-bench-runner-") as tmp:
        figures = dry_run(protocol, Path(tmp) / "dry-run")
        figures.update(fault_latency(protocol, Path(tmp) / "fault"))
    if json_output:
        print(json.dumps(figures, indent=2))
        return 0
    refused = (
        f"refused by the pre-flight ({figures['preflight_problems']} problems), run with force"
        if figures["preflight_problems"]
        else "passes the pre-flight"
    )
    print(f"runner benchmark: {figures['protocol']} ({refused}) on the built-in simulated bench, virtual clock")
    print(
        f"  steps measured              {figures['steps']} / {figures['steps_planned']} ({figures['status']}"
        + (f": {figures['reason']})" if figures["reason"] != figures["status"] else ")")
    )
    print(f"  wall time                   {figures['wall_s']:.2f} s (bench opening {figures['open_s']:.2f} s)")
    print(f"  bench time represented      {figures['bench_s']:.1f} s")
    print(f"  speedup                     {figures['speedup']:.1f}x")
    print(f"  per-step overhead           {figures['per_step_wall_s'] * 1e3:.0f} ms wall per step")
    print(f"fault to HV zero: breakdown at {FAULT_AT_V / 1e3:g} kV (run ended: {figures['fault_reason']})")
    print(
        f"  fault -> generator output off  {figures['fault_to_off_bench_s'] * 1e3:.1f} ms bench, "
        f"{figures['fault_to_off_wall_s'] * 1e3:.1f} ms wall"
    )
    print(
        f"  fault -> true HV < {ZERO_BELOW_V:g} V         {figures['fault_to_zero_s'] * 1e3:.1f} ms bench "
        "(amplifier slew included)"
    )
    return 0
