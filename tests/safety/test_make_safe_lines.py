"""One readable line per instrument that could not be made safe (issue 27): the terminal gets
`make_safe failed for NAME: Type: message`, the traceback goes to DEBUG (`-vv`) only."""

from __future__ import annotations

import logging
import subprocess
import sys
from pathlib import Path

import pytest
import pyvisa

from dea_bench.bench.config import load_bench
from dea_bench.bench.open import open_bench
from dea_bench.core.clock import VirtualClock

ROOT = Path(__file__).resolve().parents[2]


def test_an_instrument_that_cannot_be_made_safe_is_one_line_with_the_traceback_at_debug(
    caplog: pytest.LogCaptureFixture,
) -> None:
    clock = VirtualClock()
    bench = open_bench(load_bench(None), clock)
    try:
        pyvisa.ResourceManager("@py").close()  # the generator and the meter sessions are gone
        with caplog.at_level(logging.DEBUG, logger="dea_bench.bench.open"):
            failures = bench.make_safe()
    finally:
        bench.close()
    assert failures  # the generator could not be made safe
    errors = [r for r in caplog.records if r.name == "dea_bench.bench.open" and r.levelno >= logging.ERROR]
    assert errors and all(r.exc_info is None and "\n" not in r.getMessage() for r in errors)
    assert any(r.getMessage().startswith("make_safe failed for function generator: InstrumentError: ") for r in errors)
    debug = [r for r in caplog.records if r.name == "dea_bench.bench.open" and r.levelno == logging.DEBUG]
    assert debug and all(r.exc_info is not None for r in debug)


BENCH = """
[function_generator]
timeout_s = "0.2s"
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
timeout_s = "0.2s"
[pressure_head]
[transducer]
[camera]
width = 640
height = 480
[simulation]
seed = 5
[simulation.camera]
metres_per_pixel = "100um"
[[simulation.faults]]
kind = "timeout"
instrument = "function_generator"
at_voltage = "0.9kV"
"""

PROTOCOL = """
name = "silent-generator"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0.5kV", "1kV"]
dwell = "1s"
ramp_rate = "1kV/s"
ramp_step = "250V"
"""


def test_the_cli_prints_no_traceback_for_a_generator_that_cannot_be_made_safe(tmp_path: Path) -> None:
    (tmp_path / "b.toml").write_text(BENCH)
    (tmp_path / "p.toml").write_text(PROTOCOL)
    done = subprocess.run(
        [sys.executable, "-m", "dea_bench.cli", "run", str(tmp_path / "p.toml"), "--bench", str(tmp_path / "b.toml")]
        + ["--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"},
        timeout=300,
    )
    assert done.returncode == 1, done.stderr  # nothing could verify the HV off: DANGER, exit 1
    assert "Traceback" not in done.stderr
    lines = [line for line in done.stderr.splitlines() if "make_safe failed for" in line]
    assert lines and all(": InstrumentError" in line or ": HvOffUnverified" in line for line in lines), lines
