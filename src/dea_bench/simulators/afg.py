"""A simulated Tektronix AFG3022C: the AFG3000 SCPI subset the bench uses, as strict as the hardware.

Per channel: the load setting (`OUTPut#:IMPedance`, 1 ohm..10 kohm or INFinity; default
50 ohm), the function shape, the DC level (`...VOLTage...:OFFSet`), the hardware limits
(`VOLTage:LIMit:HIGH|LOW`) and the output state. An offset beyond +-5 V at the 50 ohm
setting (+-10 V at high-Z, scaled in between) or outside [LIMit:LOW, LIMit:HIGH] is
refused with -222 and leaves the value unchanged. The driven channel reports its real
level to the plant: with a high-Z amplifier input, (R + 50)/R times the programmed level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dea_bench.simulators.plant import Plant
from dea_bench.simulators.scpi import (
    ScpiDevice,
    ScpiError,
    expect_count,
    format_nr3,
    parse_bool,
    parse_number,
)

CHANNELS = (1, 2)
DEFAULT_LOAD_OHM = 50.0
HIGH_Z_REPLY_OHM = 9.9e37  # what the AFG answers for INFinity
MAX_OPEN_CIRCUIT_V = 10.0  # +-10 V into high-Z, i.e. +-5 V into a matched 50 ohm
_VOLT_UNITS = {"V": 1.0, "MV": 1e-3}
_OHM_UNITS = {"OHM": 1.0, "KOHM": 1e3}
SHAPES = {
    "SINUSOID": "SIN",
    "SIN": "SIN",
    "SQUARE": "SQU",
    "SQU": "SQU",
    "PULSE": "PULS",
    "PULS": "PULS",
    "RAMP": "RAMP",
    "PRNOISE": "PRN",
    "PRN": "PRN",
    "DC": "DC",
    "SINC": "SINC",
    "GAUSSIAN": "GAUS",
    "GAUS": "GAUS",
    "LORENTZ": "LOR",
    "LOR": "LOR",
    "ERISE": "ERIS",
    "ERIS": "ERIS",
    "EDECAY": "EDEC",
    "EDEC": "EDEC",
    "HAVERSINE": "HAV",
    "HAV": "HAV",
    "USER": "USER1",
    "USER1": "USER1",
    "USER2": "USER2",
    "USER3": "USER3",
    "USER4": "USER4",
    "EMEMORY": "EMEM",
    "EMEM": "EMEM",
    "EFILE": "EFIL",
    "EFIL": "EFIL",
}
RST_AMPLITUDE_VPP = 1.0  # after *RST the shape is a 1 Vpp sine


@dataclass
class ChannelState:
    """One output channel; voltages as programmed (into the load setting), V."""

    load_ohm: float = DEFAULT_LOAD_OHM
    shape: str = "SIN"
    offset_v: float = 0.0
    limit_high_v: float = 5.0
    limit_low_v: float = -5.0
    output_on: bool = False

    def level_range_v(self) -> float:
        """Return the largest |level| that the load setting allows, V."""
        if math.isinf(self.load_ohm):
            return MAX_OPEN_CIRCUIT_V
        return MAX_OPEN_CIRCUIT_V * self.load_ohm / (self.load_ohm + 50.0)


class SimulatedAFG3000:
    """The AFG3022C behind a SCPI parser; `drive_channel` is wired to the plant's amplifier."""

    def __init__(
        self, plant: Plant | None, *, drive_channel: int = 1, serial: str = "C012345", firmware: str = "3.1.2"
    ) -> None:
        self._plant = plant
        self.drive_channel = drive_channel
        self.channels = {n: ChannelState() for n in CHANNELS}
        self.scpi = ScpiDevice(f"TEKTRONIX,AFG3022C,{serial},SCPI:99.0 FV:{firmware}", reset=self.reset)
        add = self.scpi.add
        add("OUTPut#:IMPedance", write=self._set_impedance, query=self._get_impedance)
        add("OUTPut#[:STATe]", write=self._set_state, query=self._get_state)
        add("[SOURce#:]FUNCtion[:SHAPe]", write=self._set_shape, query=self._get_shape)
        add(
            "[SOURce#:]VOLTage:LIMit:HIGH",
            write=self._set_limit_high,
            query=lambda s, p: self._query_value(s, p, "limit_high_v"),
        )
        add(
            "[SOURce#:]VOLTage:LIMit:LOW",
            write=self._set_limit_low,
            query=lambda s, p: self._query_value(s, p, "limit_low_v"),
        )
        add(
            "[SOURce#:]VOLTage[:LEVel][:IMMediate]:OFFSet",
            write=self._set_offset,
            query=lambda s, p: self._query_value(s, p, "offset_v"),
        )

    def handle_line(self, line: str) -> str | None:
        """Execute one SCPI message line; return the reply line or None."""
        reply = self.scpi.handle_line(line)
        self._report()
        return reply

    def reset(self) -> None:
        """*RST: 50 ohm load setting, output off, level 0, sine shape, default limits."""
        self.channels = {n: ChannelState() for n in CHANNELS}

    def _channel(self, suffixes: list[int]) -> ChannelState:
        number = suffixes[0]
        if number not in self.channels:
            raise ScpiError(-114, f"channel {number} (the AFG3022C has 1 and 2)")
        return self.channels[number]

    def _report(self) -> None:
        if self._plant is None:
            return
        ch = self.channels[self.drive_channel]
        level = ch.offset_v if ch.shape == "DC" else ch.offset_v + RST_AMPLITUDE_VPP / 2.0
        self._plant.set_generator(level, ch.output_on, ch.load_ohm)

    # ---- handlers ---------------------------------------------------------------------
    def _set_impedance(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        ohms = parse_number(params[0], minimum=1.0, maximum=10_000.0, infinity=math.inf, units=_OHM_UNITS)
        ch.load_ohm = ohms
        # The same programmed values may not fit the new setting: the level is clamped.
        span = ch.level_range_v()
        ch.limit_high_v = min(ch.limit_high_v, span)
        ch.limit_low_v = max(ch.limit_low_v, -span)
        ch.offset_v = min(max(ch.offset_v, ch.limit_low_v), ch.limit_high_v)

    def _get_impedance(self, suffixes: list[int], params: list[str]) -> str:
        ch = self._channel(suffixes)
        expect_count(params, 0)
        return format_nr3(HIGH_Z_REPLY_OHM if math.isinf(ch.load_ohm) else ch.load_ohm)

    def _set_state(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        ch.output_on = parse_bool(params[0])

    def _get_state(self, suffixes: list[int], params: list[str]) -> str:
        ch = self._channel(suffixes)
        expect_count(params, 0)
        return "1" if ch.output_on else "0"

    def _set_shape(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        shape = SHAPES.get(params[0].strip().upper())
        if shape is None:
            raise ScpiError(-224, f"shape {params[0]!r}")
        ch.shape = shape

    def _get_shape(self, suffixes: list[int], params: list[str]) -> str:
        ch = self._channel(suffixes)
        expect_count(params, 0)
        return ch.shape

    def _set_limit_high(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        span = ch.level_range_v()
        value = parse_number(params[0], minimum=-span, maximum=span, units=_VOLT_UNITS)
        if not value > ch.limit_low_v:
            raise ScpiError(-222, f"LIMit:HIGH {value:g} V not above LIMit:LOW {ch.limit_low_v:g} V")
        ch.limit_high_v = value
        ch.offset_v = min(ch.offset_v, value)  # the limit clamps the output level

    def _set_limit_low(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        span = ch.level_range_v()
        value = parse_number(params[0], minimum=-span, maximum=span, units=_VOLT_UNITS)
        if not value < ch.limit_high_v:
            raise ScpiError(-222, f"LIMit:LOW {value:g} V not below LIMit:HIGH {ch.limit_high_v:g} V")
        ch.limit_low_v = value
        ch.offset_v = max(ch.offset_v, value)

    def _set_offset(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        span = ch.level_range_v()
        low, high = max(-span, ch.limit_low_v), min(span, ch.limit_high_v)
        ch.offset_v = parse_number(params[0], minimum=low, maximum=high, units=_VOLT_UNITS)

    def _query_value(self, suffixes: list[int], params: list[str], name: str) -> str:
        ch = self._channel(suffixes)
        expect_count(params, 0)
        return format_nr3(getattr(ch, name))
