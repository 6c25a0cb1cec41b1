"""A simulated SCPI DAQ reading the HV amplifier's monitor outputs.

`MEASure:VOLTage[:DC]? [<range>[,<resolution>],](@<channels>)` answers the voltage at
each listed input, e.g. `+1.23450000E+00` (comma-separated for several channels). The
voltage monitor gives volts_per_kv x output kV, the current monitor volts_per_ua x
output uA, both plus the configured noise; an input with nothing wired reads noise.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from dea_bench.simulators.plant import Plant
from dea_bench.simulators.scpi import ScpiDevice, ScpiError, parse_number
from dea_bench.simulators.scpi import parse_channel_list as scpi_channel_list

CHANNEL_RANGE = (101, 120)  # one 20-channel multiplexer card
NOISE_BLOCK = 1024  # a session's noise is drawn this many readings at a time


@dataclass(frozen=True)
class MonitorWiring:
    """Which DAQ input sees which amplifier monitor, and the monitors' scales."""

    voltage_channel: int = 101
    volts_per_kv: float = 1.0
    current_channel: int = 102
    volts_per_ua: float = 0.01


def parse_channel_list(text: str) -> list[int]:
    """Parse a SCPI channel list `(@101)`, `(@101,102)` or `(@101:103)` of the DAQ's card."""
    return scpi_channel_list(text, CHANNEL_RANGE)


class SimulatedDaq:
    """The monitor meter: SCPI on top of the plant's true HV output and current.

    Each client session (`session()`, one per connection) reads with noise of its own:
    the first from the plant's seeded generator, every later one (a watchdog's second
    session) from a generator of its own, so a second client does not change what the
    first one reads in a seeded dry run.
    """

    def __init__(
        self,
        plant: Plant,
        wiring: MonitorWiring,
        *,
        serial: str = "SIM0001",
        noise: np.random.Generator | None = None,
    ) -> None:
        self._plant = plant
        self.wiring = wiring
        self._serial = serial
        self._noise = noise  # None: the plant's generator
        self._normals: list[float] = []  # this session's next standard normals
        self._scans: dict[str, list[int]] = {}  # plain scan lines run before -> their channels
        self._scanned: list[int] | None = None  # the channels of the plain scan just run
        self._sessions = 0
        self._sessions_lock = threading.Lock()
        self.scpi = ScpiDevice(f"DEA-BENCH,SIMDAQ,{serial},1.0")
        self.scpi.add("MEASure:VOLTage[:DC]", query=self._measure)

    def session(self) -> SimulatedDaq:
        """Return the handler of one more client connection (see the class docstring)."""
        with self._sessions_lock:
            self._sessions += 1
            count = self._sessions
        if count == 1:
            return self
        noise = np.random.default_rng([self._plant.settings.sim.seed, count])
        return SimulatedDaq(self._plant, self.wiring, serial=self._serial, noise=noise)

    def _gauss(self, sigma: float) -> float:
        if self._noise is None:
            return self._plant.gauss(sigma)
        if not sigma > 0:
            return 0.0
        if not self._normals:  # drawn in blocks: one numpy call per NOISE_BLOCK readings
            self._normals = self._noise.standard_normal(NOISE_BLOCK).tolist()
        return sigma * self._normals.pop()

    def handle_line(self, line: str) -> str | None:
        """Execute one SCPI message line; return the reply line or None.

        A line that was a plain scan before (`MEAS:VOLT:DC? (@...)` alone, run without
        error) is remembered with its channels and measured again without the SCPI layer:
        the same reply for the same text (a watchdog sends one line 200 times a second)."""
        channels = self._scans.get(line)
        if channels is not None:
            return self._scan_reply(channels)
        self._scanned = None
        reply = self.scpi.handle_line(line)
        scanned, self._scanned = self._scanned, None
        if scanned is not None and self.scpi.is_one_unit(line) and len(self._scans) < 64:
            self._scans[line] = scanned
        return reply

    def read_input_v(self, channel: int) -> float:
        """Return the voltage at DAQ input `channel`, V (monitor output plus noise)."""
        return self.read_inputs_v([channel])[0]

    def read_inputs_v(self, channels: list[int]) -> list[float]:
        """Return the voltage at each DAQ input of `channels`, V: one scan, at one instant."""
        wiring, plant = self.wiring, self._plant
        output_v, current_a = plant.monitor_outputs()
        sigma = plant.settings.sim.monitor_noise_v
        values = []
        for channel in channels:
            noise = self._gauss(sigma)
            if channel == wiring.voltage_channel:
                values.append(wiring.volts_per_kv * output_v / 1e3 + noise)
            elif channel == wiring.current_channel:
                values.append(wiring.volts_per_ua * current_a / 1e-6 + noise)
            else:
                values.append(noise)
        return values

    def _measure(self, suffixes: list[int], params: list[str]) -> str:
        if not params:
            raise ScpiError(-109, "MEASure:VOLTage:DC? needs a channel list (@<channel>)")
        if len(params) > 3:
            raise ScpiError(-108, f"too many parameters: {params!r}")
        for setting in params[:-1]:  # range and resolution: accepted, as AUTO does
            if setting.strip().upper() not in ("AUTO", "DEF", "DEFAULT"):
                parse_number(setting, minimum=0.0, maximum=1000.0, units={"V": 1.0})
        channels = scpi_channel_list(params[-1], CHANNEL_RANGE)
        if len(params) == 1:  # the plain form: `handle_line` may remember it
            self._scanned = channels
        return self._scan_reply(channels)

    def _scan_reply(self, channels: list[int]) -> str:
        return ",".join([f"{value:+.8E}" for value in self.read_inputs_v(channels)])
