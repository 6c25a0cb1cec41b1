"""Breakdown detection in a wave (part of `dea-bench benchmark runner`): a breakdown injected on
a square's rising edge, at its top, on its falling edge, and during a DC hold, at 0.1, 1 and
10 Hz; the bench time from the fault to the generator's output off. Target: within one
watchdog period (5 ms at 200 Hz) in every phase.

Each run is a cyclic protocol of one wave (0-2 kV, three cycles, the fault in the second)
or one hold on the built-in simulated bench with a faster amplifier (100 kV/s, so a 10 Hz
square's edges, 20 ms, fit its half periods) and a 30 fps camera, through the cyclic loop
on the virtual clock. The pre-flight is not asked: a 10 Hz wave on this balloon lies at
its water column's resonance, which the pre-flight refuses, and the watchdog is what is
measured here. The fault's time is placed from the trigger time of the same run without
the fault (the virtual clock makes the two identical up to the fault).
"""

from __future__ import annotations

import io
import tempfile
import threading
from pathlib import Path
from typing import Any

from dea_bench.bench.config import BenchConfig, simulated_bench_config
from dea_bench.bench.open import open_bench
from dea_bench.core.clock import VirtualClock
from dea_bench.protocols.cyclic.loop import run_cyclic
from dea_bench.protocols.cyclic.protocol import load_cyclic
from dea_bench.protocols.cyclic.row import COLUMNS
from dea_bench.run.live import PlainLive
from dea_bench.run.record import Recorder, read_events
from dea_bench.simulators.config import FaultSpec

FREQUENCIES_HZ = (0.1, 1.0, 10.0)
SLEW_V_PER_S = 1e5
FRAME_INTERVAL_S = 1 / 30
HIGH_V = 2000.0
# Where in the second cycle each fault falls, as a fraction of the edge or the period.
PHASES = ("rising edge", "top", "falling edge")
PROTOCOL = """kind = "cyclic"
name = "wave-latency"
pressure = "1.37kPa"
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.80MPa"
"""
WAVE = """[[steps]]
waveform = "square"
high = "{high}V"
frequency = "{f}Hz"
cycles = 3
frames_per_cycle = 4
"""
HOLD = """[[steps]]
waveform = "dc"
level = "{high}V"
duration = "4s"
frame_interval = "1s"
"""


def _bench(fault_after_s: float | None) -> BenchConfig:
    base = simulated_bench_config()
    assert base.simulation is not None
    amplifier = base.amplifier.model_copy(update={"slew_rate_v_per_s": SLEW_V_PER_S})
    camera = base.simulation.camera.model_copy(update={"frame_interval_s": FRAME_INTERVAL_S})
    faults = [] if fault_after_s is None else [FaultSpec(kind="breakdown", after_s=fault_after_s)]
    simulation = base.simulation.model_copy(update={"camera": camera, "faults": faults})
    return base.model_copy(update={"amplifier": amplifier, "simulation": simulation})


def _run(protocol_path: Path, config: BenchConfig, folder: Path) -> tuple[Any, list[dict[str, Any]], Any]:
    protocol = load_cyclic(protocol_path)
    clock = VirtualClock()
    bench = open_bench(config, clock, protocol.membrane(protocol.cases()[0].radius_m))
    plant = bench.plant
    recorder = Recorder(
        folder,
        protocol_path=protocol_path,
        protocol_text=protocol.text,
        bench_path=None,
        bench_text=None,
        columns=COLUMNS,
    )
    try:
        result = run_cyclic(protocol, bench, recorder, clock, threading.Event(), live=PlainLive(io.StringIO()))
    finally:
        bench.close()
    events = list(plant.events) if plant is not None else []
    return result, read_events(folder), events


def _fault_time(kind: str, frequency_hz: float | None, events: list[dict[str, Any]], phase: str) -> float:
    """The bench time of a fault in `phase`, placed off the watchdog's 5 ms grid on purpose."""
    if kind == "hold":
        start = next(e for e in events if e["kind"] == "hv_enabled")["time_s"]
        return float(start) + 2.3731
    assert frequency_hz is not None
    start_s = float(next(e for e in events if e["kind"] == "wave_started")["start_s"])
    period_s, edge_s = 1.0 / frequency_hz, HIGH_V / SLEW_V_PER_S
    into_s = {
        "rising edge": 0.4731 * edge_s,
        "top": edge_s + 0.4731 * (0.5 * period_s - edge_s),
        "falling edge": 0.5 * period_s + 0.4731 * edge_s,
    }[phase]
    return start_s + period_s + into_s


def one_latency(kind: str, frequency_hz: float | None, phase: str, folder: Path) -> dict[str, Any]:
    """Run once clean to place the fault, once with it; the fault-to-output-off figures."""
    folder.mkdir(parents=True, exist_ok=True)
    text = PROTOCOL + (HOLD.format(high=HIGH_V) if kind == "hold" else WAVE.format(high=HIGH_V, f=frequency_hz))
    path = folder / "wave-latency.toml"
    path.write_text(text, encoding="utf-8")
    _, clean_events, _ = _run(path, _bench(None), folder / "clean")
    fault_s = _fault_time(kind, frequency_hz, clean_events, phase)
    result, events, plant_events = _run(path, _bench(fault_s), folder / "fault")
    fired_s = next(t for t, text in plant_events if text.startswith("fault breakdown"))
    off_s = min(t for t, text in plant_events if text == "generator output off" and t >= fired_s)
    abort = next((e for e in events if e["kind"] == "abort"), {})
    return {
        "what": "dc hold" if kind == "hold" else f"square {frequency_hz:g} Hz",
        "phase": phase,
        "fault_s": fired_s,
        "reason": result.reason,
        "seen_by": abort.get("source", "step loop"),
        "fault_to_off_bench_s": off_s - fired_s,
    }


def wave_latencies(folder: Path | None = None) -> list[dict[str, Any]]:
    """Every phase at every frequency, and a hold; the figures of each."""
    with tempfile.TemporaryDirectory(prefix="dea-bench-wave-") as tmp:
        base = Path(folder or tmp)
        out = [
            one_latency("wave", f, phase, base / f"{f:g}Hz-{phase.replace(' ', '-')}")
            for f in FREQUENCIES_HZ
            for phase in PHASES
        ]
        out.append(one_latency("hold", None, "hold", base / "hold"))
    return out


def print_latencies(figures: list[dict[str, Any]], period_s: float) -> bool:
    """Print the table; return whether every fault was off within one watchdog period."""
    print(
        f"breakdown in a wave: 0-{HIGH_V / 1e3:g} kV square (3 cycles, fault in the second) or a "
        f"{HIGH_V / 1e3:g} kV hold; amplifier {SLEW_V_PER_S / 1e3:g} kV/s, bench time"
    )
    print("  wave            phase          fault at    seen by     -> output off   run ended")
    for f in figures:
        print(
            f"  {f['what']:<15} {f['phase']:<13} {f['fault_s']:8.3f} s   {f['seen_by']:<10}  "
            f"{f['fault_to_off_bench_s'] * 1e3:6.2f} ms      {f['reason']}"
        )
    worst = max(f["fault_to_off_bench_s"] for f in figures)
    met = worst <= period_s + 1e-9 and all(f["reason"] == "breakdown" for f in figures)
    print(
        f"  worst {worst * 1e3:.2f} ms (target: within one watchdog period, {period_s * 1e3:g} ms, "
        f"every phase, reason breakdown): {'met' if met else 'NOT met'}"
    )
    return met
