"""Helpers shared by the simulated-bench tests: serial ports, and the quick sweep and small bench."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import serial


def close_port(port: serial.SerialBase) -> None:
    """Close a pyserial port; for socket:// skip pyserial's 0.3 s "quick reconnect" sleep."""
    sock = getattr(port, "_socket", None)
    if sock is None:
        port.close()
        return
    port._socket = None
    port.is_open = False
    sock.close()


@contextmanager
def open_port(address: str, baudrate: int) -> Iterator[serial.SerialBase]:
    """Open a pyserial port (1 s timeout) at `address`; close it with `close_port`."""
    port = serial.serial_for_url(address, baudrate=baudrate, timeout=1.0)
    try:
        yield port
    finally:
        close_port(port)


def quick_protocol(name: str, steps: str) -> str:
    """A balloon protocol (TOML text) of the paper's membrane at 1.37 kPa, one frame a step.

    `steps`: the `[voltage] steps` array as TOML, e.g. '"0.5kV", "1kV"'.
    """
    return f"""
name = "{name}"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = [{steps}]
dwell = "1s"
ramp_rate = "1kV/s"
ramp_step = "250V"
[settling]
settle = "0.5s"
"""


# A simulated bench with every monitor, the interlock and the transducer, and a small
# frame (640 x 480 at 100 um/px still holds the 32 mm pipe) that keeps a dry run fast.
SMALL_BENCH = """
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
[interlock]
[pressure_head]
[transducer]
[camera]
width = 640
height = 480
[simulation]
seed = 5
[simulation.camera]
metres_per_pixel = "100um"
"""
