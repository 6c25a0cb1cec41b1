"""`dea-bench benchmark runner`: how fast a dry run is, and how fast the watchdog turns HV off.

1. The dry run of the Fig. 7 sweep (paper-fig7-voltage-sweep.toml, shipped with the
   package so an installed copy runs it from any folder) on the built-in simulated bench,
   through the real stack (drivers -> pyvisa/pyserial -> simulators on loopback, rendered
   frames -> vision), on the virtual clock: its wall time, the bench time it represents,
   their ratio (speedup) and the wall time per step. The modules a run loads on top of
   the runner (the simulators, scipy.integrate) are imported first and timed apart: a
   process pays them once, whatever the protocol's length.
2. The watchdog in that run: the sample rate it achieved in bench time, and the wall time
   one sample costs on its own sessions (the rate it could sustain on a real clock).
3. A breakdown during a ramp, a dwell and a measurement (the camera's frames; here a
   30 fps camera, so bench time passes while it grabs) of step 10 (0.9 -> 1 kV), placed
   from the timeline of the same run without the fault: the bench time and wall time from
   the fault to the generator's output off, and the bench time until the simulated
   amplifier's true output is below 1 V (its slew included). Target: <= 10 ms each.
4. A breakdown in a wave (`dea_bench.benchmarks.wave_latency`): on a square's rising edge,
   top and falling edge at 0.1, 1 and 10 Hz, and in a DC hold, through the cyclic loop:
   the bench time to the generator's output off. Target: within one watchdog period.
"""

from __future__ import annotations

import dataclasses
import importlib
import io
import json
import logging
import math
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from dea_bench.bench.config import BenchConfig, load_bench, simulated_bench_config
from dea_bench.bench.open import open_bench
from dea_bench.benchmarks.wave_latency import print_latencies, wave_latencies
from dea_bench.core.clock import VirtualClock
from dea_bench.protocols.balloon.loop import run_protocol
from dea_bench.protocols.balloon.protocol import BalloonProtocol, load_protocol
from dea_bench.protocols.balloon.row import COLUMNS
from dea_bench.protocols.preflight import preflight
from dea_bench.run.live import PlainLive
from dea_bench.run.record import Recorder, read_events, read_run, read_steps
from dea_bench.safety.watchdog_check import measure_rate
from dea_bench.safety.watchdog_sessions import open_watchdog_sessions
from dea_bench.simulators.config import FaultSpec

PROTOCOL_FILE = "paper-fig7-voltage-sweep.toml"  # in dea_bench/data: a copy of protocols/ (a test keeps them equal)
FRAME_INTERVAL_S = 1 / 30  # the latency runs' camera: 30 frames per second of bench time
FAULT_STEP = 10  # the step whose ramp, dwell or frames the breakdown falls in
TARGET_S = 10e-3  # fault to output off, in each phase
SPEEDUP_TARGET = 50.0  # bench time over wall time of a dry run
FRESH_RUNS = 3  # first dry runs in fresh processes; the headline is the fastest
ZERO_BELOW_V = 1.0
# What a dry run imports on top of the runner (the runner has brought vision already).
RUN_MODULES = (
    "dea_bench.simulators.bench",
    "pyvisa",
    "pyvisa_py",
    "serial.urlhandler.protocol_socket",
    "dea_bench.model.calibrate",
    "dea_bench.model.stability",
    "dea_bench.model.ritz_shape",
)


@contextmanager
def packaged_file(name: str) -> Iterator[Path]:
    """Yield the path of `name` in the installed package's data (dea_bench/data)."""
    with resources.as_file(resources.files("dea_bench") / "data" / name) as path:
        yield path


@contextmanager
def packaged_protocol() -> Iterator[BalloonProtocol]:
    """Yield the shipped Fig. 7 protocol, loaded from the installed package's data."""
    with packaged_file(PROTOCOL_FILE) as path:
        yield load_protocol(path)


def _recorder(folder: Path, protocol: BalloonProtocol) -> Recorder:
    return Recorder(
        folder,
        protocol_path=protocol.path,
        protocol_text=protocol.text,
        bench_path=None,
        bench_text=None,
        columns=COLUMNS,
    )


class PartTimer:
    """Wall time of a run split by part: each wrapped call's time, less the wrapped calls inside it."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._stack: list[list[float]] = []  # per open call: [start, time taken by calls inside it]
        self._undo: list[tuple[Any, str, Any]] = []

    def wrap(self, owner: Any, name: str, part: str) -> None:
        original = getattr(owner, name)
        timer = self

        def timed(*args: Any, **kwargs: Any) -> Any:
            if threading.current_thread() is not threading.main_thread():
                return original(*args, **kwargs)  # the frame writer, a server: not the run's own time
            frame = [time.perf_counter(), 0.0]
            timer._stack.append(frame)
            try:
                return original(*args, **kwargs)
            finally:
                timer._stack.pop()
                spent = time.perf_counter() - frame[0]
                timer.seconds[part] = timer.seconds.get(part, 0.0) + spent - frame[1]
                if timer._stack:
                    timer._stack[-1][1] += spent

        setattr(owner, name, timed)
        self._undo.append((owner, name, original))

    def restore(self) -> None:
        for owner, name, original in reversed(self._undo):
            setattr(owner, name, original)
        self._undo.clear()


@contextmanager
def timed_parts() -> Iterator[PartTimer]:
    """Split the run's wall time: instrument I/O, watchdog, frames, vision, model, record, plant."""
    from dea_bench.drivers import transport
    from dea_bench.protocols.balloon import loop as runner
    from dea_bench.run.record import Recorder as RecorderClass
    from dea_bench.safety.watchdog import Watchdog
    from dea_bench.simulators.camera import SimulatedCamera
    from dea_bench.simulators.plant import Plant
    from dea_bench.vision import tracking

    timer = PartTimer()
    for owner in (transport.VisaTransport, transport.SerialTransport):
        timer.wrap(owner, "query", "instrument I/O")
        timer.wrap(owner, "write", "instrument I/O")
    timer.wrap(Watchdog, "_sample", "watchdog samples")
    timer.wrap(SimulatedCamera, "grab", "frames (rendering)")
    timer.wrap(tracking.TrackingVision, "__call__", "vision")
    timer.wrap(runner, "check_steps", "model (predictions)")
    for name in ("step", "event", "save_frame"):
        timer.wrap(RecorderClass, name, "record")
    timer.wrap(Plant, "_advance", "simulated physics")
    try:
        yield timer
    finally:
        timer.restore()


def dry_run(protocol: BalloonProtocol, folder: Path, split_parts: bool = False, live: Any = None) -> dict[str, Any]:
    """Run `protocol` on the built-in simulated bench; return its timings and the watchdog's figures.

    With `split_parts` the wall time is also split by part (`wall_split_s`); the timer's own
    cost (~100,000 wrapped calls) then slows the run, so the speedup comes from a run without it.
    `live`: the run's live display (default: the plain table, into a string).
    """
    config = load_bench(None)
    _, problems = preflight(protocol, config)
    clock = VirtualClock()
    wall0 = time.perf_counter()
    bench = open_bench(config, clock, protocol.membrane(protocol.cases()[0].radius_m))
    open_s = time.perf_counter() - wall0
    bench0 = clock.now()
    try:
        # force: a simulated bench only; the pre-flight's verdict is reported beside the figures.
        with timed_parts() if split_parts else nullcontext(None) as parts:
            run0 = time.perf_counter()
            result = run_protocol(
                protocol,
                bench,
                _recorder(folder, protocol),
                clock,
                threading.Event(),
                live=live if live is not None else PlainLive(io.StringIO()),
                force=True,
            )
            run_s = time.perf_counter() - run0
        wall_s = time.perf_counter() - wall0
        bench_s = clock.now() - bench0
        split = dict(parts.seconds) if parts is not None else {}
        if parts is not None:
            split["the step loop and the rest"] = run_s - sum(split.values())
        # The rate a real clock could sustain: a fresh set of the watchdog's VISA sessions (on
        # the virtual clock the run's own samples went in-process), timed in wall time.
        sessions = open_watchdog_sessions(config, bench.addresses, bench.amplifier.settings)
        assert sessions is not None  # the built-in bench has both monitors
        try:
            rate = measure_rate(sessions, samples=400, max_s=2.0)
        finally:
            sessions.close()
    finally:
        bench.close()
    watchdog = read_run(folder).get("watchdog") or {}
    steps = max(result.steps_completed, 1)
    return {
        "protocol": PROTOCOL_FILE,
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
        "watchdog_rate_hz": watchdog.get("rate_hz"),
        "watchdog_achieved_hz": watchdog.get("achieved_rate_hz"),
        "watchdog_samples": watchdog.get("samples"),
        "watchdog_sampled_s": watchdog.get("sampled_s"),
        "watchdog_missed": watchdog.get("missed"),
        "watchdog_sample_wall_s": 1.0 / rate.achievable_hz,
        "watchdog_achievable_hz": rate.achievable_hz,
        "wall_split_s": split,
    }


def live_page_cost(protocol: BalloonProtocol, folder: Path) -> dict[str, Any]:
    """What the live page (`run --view`) costs the step loop: its hooks' wall time per step,
    one refresh (state, frame, panel, trace) drawn on the server's thread, and the dry run's
    wall time with a client refreshing the page back to back (the worst case: a browser
    refreshes once a second) against the same run without the page."""
    import urllib.request

    from dea_bench.protocols.balloon.live_page import PANEL
    from dea_bench.run.live import LiveGroup
    from dea_bench.run.live_page import LivePage

    folder.mkdir(parents=True, exist_ok=True)
    without = dry_run(protocol, folder / "without-page")
    page = LivePage(protocol.name, folder / "with-page", threading.Event(), PANEL, port=0)
    hooks_s = [0.0]

    def timed(hook: Any) -> Any:
        def call(*args: Any) -> None:
            start = time.perf_counter()
            hook(*args)
            hooks_s[0] += time.perf_counter() - start

        return call

    page.step, page.frame = timed(page.step), timed(page.frame)  # type: ignore[method-assign]
    refreshes: list[float] = []
    done = threading.Event()

    def browser() -> None:
        while not done.is_set():
            start = time.perf_counter()
            try:
                for name in ("state.json", "frame.png", "panel.png", "trace.png"):
                    with urllib.request.urlopen(page.url + name, timeout=10) as reply:  # noqa: S310 (127.0.0.1)
                        reply.read()
            except OSError:
                continue  # the page before its first row: asked again
            refreshes.append(time.perf_counter() - start)

    client = threading.Thread(target=browser, name="benchmark-browser", daemon=True)
    client.start()
    try:
        with_page = dry_run(protocol, folder / "with-page", live=LiveGroup(PlainLive(io.StringIO()), page))
    finally:
        done.set()
        client.join(timeout=30)
        page.close()
    return {
        "hooks_per_step_s": hooks_s[0] / max(with_page["steps"], 1),
        "refresh_s": float(np.median(refreshes)) if refreshes else math.nan,
        "refreshes": len(refreshes),
        "wall_without_s": without["wall_s"],
        "wall_with_s": with_page["wall_s"],
        "bench_s": with_page["bench_s"],
    }


def _latency_bench(fault_after_s: float | None) -> BenchConfig:
    """The built-in bench with a 30 fps camera and, if given, a breakdown at `fault_after_s`."""
    base = simulated_bench_config()
    assert base.simulation is not None
    camera = base.simulation.camera.model_copy(update={"frame_interval_s": FRAME_INTERVAL_S})
    faults = [] if fault_after_s is None else [FaultSpec(kind="breakdown", after_s=fault_after_s)]
    simulation = base.simulation.model_copy(update={"camera": camera, "faults": faults})
    return base.model_copy(update={"simulation": simulation})


def _first_steps(protocol: BalloonProtocol, count: int) -> BalloonProtocol:
    """The protocol cut after its first `count` steps (the timeline up to the fault's step)."""
    voltage = protocol.spec.voltage
    levels = voltage.sequence_v()[:count]
    short = voltage.model_copy(update={"steps": levels, "start": None, "stop": None, "step": None, "repeats": 1})
    return dataclasses.replace(protocol, spec=protocol.spec.model_copy(update={"voltage": short}))


def phase_times(protocol: BalloonProtocol, folder: Path) -> dict[str, float]:
    """Run up to FAULT_STEP without a fault; return a bench time inside its ramp, dwell and frames, s."""
    rows, _ = _run(_first_steps(protocol, FAULT_STEP + 1), _latency_bench(None), folder)
    before_s, end_s = float(rows[FAULT_STEP - 1]["time_s"]), float(rows[FAULT_STEP]["time_s"])
    voltage = protocol.spec.voltage
    levels = voltage.sequence_v()
    ramp_s = abs(levels[FAULT_STEP] - levels[FAULT_STEP - 1]) / voltage.ramp_rate
    frames_s = protocol.spec.frames_per_step * FRAME_INTERVAL_S
    # The step is its ramp, its dwell, then its frames; nothing else takes bench time.
    if abs((end_s - before_s) - (ramp_s + voltage.dwell + frames_s)) > 1e-6:
        raise RuntimeError(f"step {FAULT_STEP} took {end_s - before_s:.6f} s, not ramp + dwell + frames")
    # Off the watchdog's 5 ms grid on purpose: the latency is then a real fraction of a period.
    return {
        "ramp": before_s + 0.3731 * ramp_s,
        "dwell": before_s + ramp_s + 0.5371 * voltage.dwell,
        "measurement": end_s - frames_s + 2.3731 * FRAME_INTERVAL_S,  # while the third frame is grabbed
    }


def _run(protocol: BalloonProtocol, config: BenchConfig, folder: Path, marks: dict[str, Any] | None = None) -> Any:
    """Run `protocol` on `config` (virtual clock); with `marks`, time the fault and the HV off."""
    clock = VirtualClock()
    bench = open_bench(config, clock, protocol.membrane(protocol.cases()[0].radius_m))
    plant = bench.plant
    if marks is not None:
        _watch(plant, clock, marks)
    try:
        live = PlainLive(io.StringIO())  # the run's lines and warnings kept off the figures
        result = run_protocol(
            protocol, bench, _recorder(folder, protocol), clock, threading.Event(), live=live, force=True
        )
        clock.sleep(0.5)  # the output slews to zero (1 kV at 10 kV/s: 0.1 s)
    finally:
        bench.close()
    if marks is not None and plant is not None:
        marks["plant_events"] = list(plant.events)
    return read_steps(folder), result


def _watch(plant: Any, clock: VirtualClock, marks: dict[str, Any]) -> None:
    """Record the fault's wall time, the output-off wall time, and when the true output fell below 1 V."""

    def listener(t_from: float, t_to: float) -> None:
        if "fault_wall" not in marks and plant.faults.fired:
            marks["fault_wall"] = time.perf_counter()
        if "fault_wall" in marks and "zero_s" not in marks and plant.hv_output_v < ZERO_BELOW_V:
            marks["zero_s"] = t_to

    clock.add_listener(listener)
    set_generator = plant.set_generator

    def watched(level_v: float, output_on: bool, *args: Any) -> None:
        set_generator(level_v, output_on, *args)
        if "fault_wall" in marks and "off_wall" not in marks and not output_on:
            marks["off_wall"] = time.perf_counter()

    plant.set_generator = watched  # the simulated generator calls it on every change


def fault_latency(protocol: BalloonProtocol, phase: str, fault_after_s: float, folder: Path) -> dict[str, Any]:
    """Break the membrane down at `fault_after_s` (in `phase`); time the watchdog's HV off."""
    marks: dict[str, Any] = {}
    rows, result = _run(protocol, _latency_bench(fault_after_s), folder, marks)
    events = marks["plant_events"]
    fault_s = next(t for t, text in events if text.startswith("fault breakdown"))
    off_s = min(t for t, text in events if text == "generator output off" and t >= fault_s)
    abort = next((e for e in read_events(folder) if e["kind"] == "abort"), {})
    return {
        "phase": phase,
        "fault_s": fault_s,
        "reason": result.reason,
        "seen_by": abort.get("source", "step loop"),
        "fault_to_off_bench_s": off_s - fault_s,
        "fault_to_off_wall_s": marks["off_wall"] - marks["fault_wall"],
        "fault_to_zero_s": marks["zero_s"] - fault_s,
        "steps_recorded": len(rows),
    }


def main(json_output: bool, out_dir: Path) -> int:
    """Run the measurements; print a table (or JSON with --json)."""
    # The runs' own log (the simulated stage homing, the injected breakdowns' trips) is
    # expected and would read as real faults beside the figures: kept to CRITICAL.
    with (
        packaged_protocol() as protocol,
        tempfile.TemporaryDirectory(prefix="dea-bench-runner-") as tmp,
        _quiet("dea_bench"),
    ):
        figures = first_dry_run(protocol, Path(tmp) / "dry-run")
        _fastest_of_fresh_runs(figures)
        timed = dry_run(protocol, Path(tmp) / "dry-run-split", split_parts=True)
        figures["wall_split_s"], figures["split_wall_s"] = timed["wall_split_s"], timed["wall_s"]
        times = phase_times(protocol, Path(tmp) / "timeline")
        latencies = [fault_latency(protocol, phase, t, Path(tmp) / phase) for phase, t in times.items()]
        figures["wave_latency"] = wave_latencies(Path(tmp) / "waves")
        figures["live_page"] = live_page_cost(protocol, Path(tmp) / "live-page")
    figures["latency"] = latencies
    figures["latency_target_s"] = TARGET_S
    figures["latency_met"] = all(f["fault_to_off_bench_s"] <= TARGET_S for f in latencies)
    period_s = 1.0 / figures["watchdog_rate_hz"]
    figures["wave_latency_met"] = all(
        f["fault_to_off_bench_s"] <= period_s + 1e-9 and f["reason"] == "breakdown" for f in figures["wave_latency"]
    )
    if json_output:
        print(json.dumps(figures, indent=2))
        return 0
    _print(figures)
    return 0


def _fastest_of_fresh_runs(figures: dict[str, Any]) -> None:
    """Take the headline (wall time, speedup) from the fastest of FRESH_RUNS first dry runs,
    each in a fresh process (this one's and FRESH_RUNS - 1 children's): each is still the
    ratio in one run, with a process's first-run costs; the fastest filters out the other
    load of a shared machine, which only ever slows a run (+-25 % here). All are kept."""
    runs = [figures] + [_child_dry_run() for _ in range(FRESH_RUNS - 1)]
    figures["fresh_speedups"] = [run["speedup"] for run in runs]
    best = max(runs, key=lambda run: run["speedup"])
    for key in ("wall_s", "open_s", "bench_s", "speedup", "per_step_wall_s", "imports_s", "speedup_with_imports"):
        figures[key] = best[key]
    figures["speedup_met"] = figures["speedup"] >= SPEEDUP_TARGET


def _child_dry_run() -> dict[str, Any]:
    """One dry run's timings from a fresh Python process (`python -m dea_bench.benchmarks.runner`)."""
    done = subprocess.run(
        [sys.executable, "-m", "dea_bench.benchmarks.runner"], capture_output=True, text=True, timeout=300, check=False
    )
    if done.returncode != 0:
        raise RuntimeError(f"the child dry run failed ({done.returncode}): {done.stderr.strip()[-500:]}")
    figures: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return figures


def first_dry_run(protocol: BalloonProtocol, folder: Path) -> dict[str, Any]:
    """A process's first dry run (`dry_run`), its imports timed apart (`import_run_modules`)."""
    imports_s = import_run_modules()
    figures = dry_run(protocol, folder)
    figures["imports_s"] = imports_s
    figures["speedup_with_imports"] = figures["bench_s"] / (figures["wall_s"] + imports_s)
    return figures


def _child_main() -> None:
    """A fresh process's one dry run: its timings as one line of JSON on stdout."""
    with (
        packaged_protocol() as protocol,
        tempfile.TemporaryDirectory(prefix="dea-bench-runner-") as tmp,
        _quiet("dea_bench"),
    ):
        figures = first_dry_run(protocol, Path(tmp) / "dry-run")
    print(json.dumps({k: v for k, v in figures.items() if isinstance(v, (int, float, str)) or v is None}))


def import_run_modules() -> float:
    """Import what a dry run loads on top of the runner (the simulators with their plant,
    scene and the frames' integrator, scipy.integrate; the drivers' pyvisa, pyvisa-py and
    pyserial; the model's calibration and validity checks) and return the seconds it took:
    once per process, like Python's own start-up, so outside the run's wall time (and
    printed beside it). A test runs a dry run after it and finds nothing left to load."""
    start = time.perf_counter()
    for name in RUN_MODULES:
        importlib.import_module(name)
    from dea_bench.run.provenance import build_stamp

    build_stamp()  # an installed package's stamp module (none in a source tree), read at the record's start
    return time.perf_counter() - start


@contextmanager
def _quiet(name: str) -> Iterator[None]:
    """Keep logger `name` to CRITICAL for the block (its records would read as real faults)."""
    logger = logging.getLogger(name)
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def _print(figures: dict[str, Any]) -> None:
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
    met = "met" if figures["speedup"] >= SPEEDUP_TARGET else "NOT met"
    each = ", ".join(f"{value:.1f}x" for value in figures.get("fresh_speedups", [figures["speedup"]]))
    runs = len(figures.get("fresh_speedups", [0]))
    print(
        f"  speedup                     {figures['speedup']:.1f}x (target >= {SPEEDUP_TARGET:g}x: {met}; "
        f"the fastest of {runs} first runs in fresh processes: {each})"
    )
    if "imports_s" in figures:
        print(
            f"  imports before the run      {figures['imports_s']:.2f} s (once per process: simulators, plant, "
            f"pyvisa, pyserial, scipy; with them {figures['speedup_with_imports']:.1f}x)"
        )
    print(f"  per-step overhead           {figures['per_step_wall_s'] * 1e3:.0f} ms wall per step")
    steps = max(figures["steps"], 1)
    print(f"  per step, by part (wall; a second run with the part timer on, {figures['split_wall_s']:.2f} s):")
    for part, seconds in sorted(figures["wall_split_s"].items(), key=lambda item: -item[1]):
        print(f"    {part:<28}{seconds / steps * 1e3:8.1f} ms  ({seconds:5.2f} s)")
    print(
        f"watchdog ({figures['watchdog_rate_hz']:g} Hz; in the dry run its samples go in-process to the "
        "simulated meter, its HV off through its own generator session)"
    )
    print(
        f"  achieved in the dry run     {figures['watchdog_achieved_hz']:.1f} Hz of bench time "
        f"({figures['watchdog_samples']} samples over {figures['watchdog_sampled_s']:.1f} s, "
        f"{figures['watchdog_missed']} missed)"
    )
    print(
        f"  one sample costs            {figures['watchdog_sample_wall_s'] * 1e3:.2f} ms wall "
        f"on its own VISA sessions (a real clock could sustain {figures['watchdog_achievable_hz']:.0f} Hz "
        "on these loopback simulators)"
    )
    print(
        f"fault to generator output off: breakdown in step {FAULT_STEP}, built-in bench with a "
        f"{1 / FRAME_INTERVAL_S:.0f} fps camera"
    )
    print("  phase         fault at   seen by     -> output off (bench, wall)   -> true HV < 1 V   run ended")
    for f in figures["latency"]:
        print(
            f"  {f['phase']:<12}  {f['fault_s']:7.3f} s   {f['seen_by']:<10}  "
            f"{f['fault_to_off_bench_s'] * 1e3:6.2f} ms, {f['fault_to_off_wall_s'] * 1e3:6.2f} ms     "
            f"{f['fault_to_zero_s'] * 1e3:7.1f} ms        {f['reason']}"
        )
    worst = max(f["fault_to_off_bench_s"] for f in figures["latency"])
    verdict = "met" if figures["latency_met"] else "NOT met"
    period_ms = 1e3 / figures["watchdog_rate_hz"]
    print(
        f"  worst {worst * 1e3:.2f} ms of bench time (target <= {TARGET_S * 1e3:g} ms in each phase): {verdict}; "
        f"a fault waits at most one sample period ({period_ms:g} ms) for the watchdog"
    )
    print_latencies(figures["wave_latency"], 1.0 / figures["watchdog_rate_hz"])
    page = figures["live_page"]
    print("the live page (run --view), the same dry run")
    print(
        f"  its hooks in the step loop  {page['hooks_per_step_s'] * 1e6:.1f} us wall per step "
        "(a row appended, a frame's reference kept)"
    )
    print(
        f"  one refresh                 {page['refresh_s'] * 1e3:.0f} ms wall on the server's thread "
        "(state, frame with its overlay, panel, trace); a browser asks once a second"
    )
    slower = page["wall_with_s"] / page["wall_without_s"] - 1.0
    print(
        f"  refreshed back to back      {page['refreshes']} refreshes during the run (as fast as the page "
        f"answers): {page['wall_with_s']:.2f} s wall against {page['wall_without_s']:.2f} s without the page "
        f"({slower:+.0%}: a dry run never waits for the bench, so it shares the CPU with the drawing)"
    )


if __name__ == "__main__":  # a child of `_child_dry_run`
    _child_main()
