"""A simulated SCPI relay unit whose one wired channel is the HV amplifier's interlock loop.

`ROUTe:CLOSe (@<ch>)` closes, `ROUTe:OPEN (@<ch>)` opens, `ROUTe:CLOSe? (@<ch>)` and
`ROUTe:OPEN? (@<ch>)` answer 1/0 per listed channel, as a Keysight 34970A/DAQ970A
actuator card does. Relays of other channels switch but are wired to nothing. `*RST`
opens every relay (so the amplifier loses its HV permission, as it would).
"""

from __future__ import annotations

from dea_bench.simulators.plant import Plant
from dea_bench.simulators.scpi import ScpiDevice, expect_count, parse_channel_list

CHANNEL_RANGE = (201, 220)  # one 20-channel actuator card in slot 2


def _channels(text: str) -> list[int]:
    return parse_channel_list(text, CHANNEL_RANGE)


class SimulatedRelayUnit:
    """The relay unit: `wired_channel` opens and closes the plant's interlock loop."""

    def __init__(self, plant: Plant, wired_channel: int = 201, *, serial: str = "SIM0002") -> None:
        self._plant = plant
        self.wired_channel = wired_channel
        self._closed: set[int] = set()
        self.scpi = ScpiDevice(f"DEA-BENCH,SIMRELAY,{serial},1.0", reset=self._reset)
        self.scpi.add("ROUTe:CLOSe", write=self._close, query=self._query_closed)
        self.scpi.add("ROUTe:OPEN", write=self._open, query=self._query_open)

    def handle_line(self, line: str) -> str | None:
        """Execute one SCPI message line; return the reply line or None."""
        return self.scpi.handle_line(line)

    def _apply(self) -> None:
        self._plant.set_interlock(self.wired_channel in self._closed)

    def _reset(self) -> None:
        self._closed.clear()
        self._apply()

    def _close(self, suffixes: list[int], params: list[str]) -> None:
        expect_count(params, 1)
        self._closed.update(_channels(params[0]))
        self._apply()

    def _open(self, suffixes: list[int], params: list[str]) -> None:
        expect_count(params, 1)
        self._closed.difference_update(_channels(params[0]))
        self._apply()

    def _query_closed(self, suffixes: list[int], params: list[str]) -> str:
        expect_count(params, 1)
        return ",".join("1" if ch in self._closed else "0" for ch in _channels(params[0]))

    def _query_open(self, suffixes: list[int], params: list[str]) -> str:
        expect_count(params, 1)
        return ",".join("0" if ch in self._closed else "1" for ch in _channels(params[0]))
