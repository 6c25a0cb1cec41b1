"""`dea-bench sim serve` as a subprocess: one JSON line of addresses, real clients, clean stop."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import pytest
import pyvisa
import serial
from zaber_motion import Units
from zaber_motion.ascii import Connection

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)


BENCH_TOML = """
description = "simulated bench for the sim serve test"
[transducer]
unit = "Pa"
[simulation]
seed = 3
"""


@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGINT])
def test_sim_serve_answers_real_clients_and_exits_cleanly(tmp_path: Path, stop_signal: int) -> None:
    bench_file = tmp_path / "bench.toml"
    bench_file.write_text(BENCH_TOML)
    process = subprocess.Popen(
        [sys.executable, "-m", "dea_bench", "sim", "serve", "--bench", str(bench_file)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        assert process.stdout is not None
        ready, _, _ = select.select([process.stdout], [], [], 30.0)  # never hang the suite
        line = process.stdout.readline() if ready else ""
        if not line:
            pytest.fail(f"sim serve printed nothing: {process.stderr.read() if process.stderr else ''}")
        addresses = json.loads(line)
        assert set(addresses) == {"function_generator", "meter", "pressure_head", "transducer", "camera"}
        rm = pyvisa.ResourceManager("@py")
        afg = rm.open_resource(
            addresses["function_generator"], read_termination="\n", write_termination="\n", timeout=2000
        )
        assert afg.query("*IDN?").startswith("TEKTRONIX,AFG3022C,")
        afg.close()
        with serial.serial_for_url(addresses["pressure_head"], baudrate=115200, timeout=2.0) as stage:
            stage.write(b"/1 get pos\n")
            assert stage.read_until(b"\r\n") == b"@01 0 OK IDLE WR 0\r\n"
        with serial.serial_for_url(addresses["transducer"], baudrate=19200, timeout=2.0) as gauge:
            gauge.write(b"A\r")
            assert gauge.read_until(b"\r").split()[2] == b"Pa"  # the bench file's unit
        if stop_signal == signal.SIGTERM:  # the other clients once: the stop is what differs
            check_zaber_motion_and_videocapture(addresses)
        process.send_signal(stop_signal)
        out, err = process.communicate(timeout=5.0)
        assert process.returncode == 0, err
        assert out == ""  # exactly one line of output
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def check_zaber_motion_and_videocapture(addresses: dict[str, str]) -> None:
    """Zaber's own library on the real clock (a short move it waits out by polling) and
    OpenCV's VideoCapture on the camera stream."""
    host, port = addresses["pressure_head"].removeprefix("socket://").split(":")
    with Connection.open_tcp(host, int(port)) as connection:
        axis = connection.detect_devices(identify_devices=False)[0].get_axis(1)
        axis.move_absolute(2000, Units.NATIVE, wait_until_idle=True)
        assert axis.get_position(Units.NATIVE) == 2000
    capture = cv2.VideoCapture(addresses["camera"], cv2.CAP_FFMPEG)
    try:
        ok, image = capture.read()
        assert ok and image.ndim == 3
    finally:
        capture.release()
