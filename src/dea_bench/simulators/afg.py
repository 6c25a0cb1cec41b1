"""A simulated Tektronix AFG3022C: the AFG3000-series SCPI command set on both channels.

The commands are written as in the AFG3000 series reference manual (long and short forms,
optional nodes, `SOURce1|2`, `OUTPut1|2`): FUNCtion[:SHAPe], FREQuency[:CW|:FIXed],
VOLTage[:LEVel][:IMMediate][:AMPLitude|:OFFSet|:HIGH|:LOW], VOLTage:UNIT, VOLTage:LIMit,
OUTPut[:STATe|:IMPedance|:POLarity], PULSe, FUNCtion:RAMP:SYMMetry, PHASe, BURSt,
TRIGger, SYSTem:ERRor and SYSTem:VERSion, and the IEEE 488.2 common commands with the
status system (`dea_bench.simulators.scpi`). Ranges and coupling live in
`afg_channel.ChannelState`. An unknown header is error -113 and, for a query, no reply.

The driven channel reports its output to the plant after every message: a DC level
(the offset) or a `Waveform` the plant samples in bench time. The plant multiplies by
(R + 50) / R for a load setting of R ohm (the amplifier's input is high-Z): x2 at the
50 ohm default that *RST restores.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from dea_bench.simulators.afg_channel import (
    BURST_DELAY_MAX_S,
    BURST_MAX_CYCLES,
    FREQUENCY_RANGE_HZ,
    HIGH_Z_REPLY_OHM,
    MIN_TRANSITION_S,
    NO_BURST_SHAPES,
    SHAPE_WORDS,
    TRIGGER_TIMER_RANGE_S,
    ChannelState,
)
from dea_bench.simulators.plant import Plant
from dea_bench.simulators.scpi import (
    ESR_PON,
    ScpiDevice,
    ScpiError,
    expect_count,
    format_nr2,
    format_nr3,
    parse_bool,
    parse_choice,
    parse_number,
    split_number_unit,
)

CHANNELS = (1, 2)
DEFAULT_LOAD_OHM = ChannelState().load_ohm
SCPI_VERSION = "1999.0"
_VOLT = {"V": 1.0, "MV": 1e-3}
_OHM = {"OHM": 1.0, "KOHM": 1e3}
_HZ = {"HZ": 1.0, "KHZ": 1e3, "MHZ": 1e6}  # SCPI: MHZ is megahertz
_S = {"S": 1.0, "MS": 1e-3, "US": 1e-6, "NS": 1e-9}
_PCT = {"PCT": 1.0}
_AMPLITUDE_UNITS = {"VPP": ("VPP", 1.0), "MVPP": ("VPP", 1e-3), "V": ("VPP", 1.0), "MV": ("VPP", 1e-3)}
_AMPLITUDE_UNITS |= {"VRMS": ("VRMS", 1.0), "MVRMS": ("VRMS", 1e-3), "DBM": ("DBM", 1.0)}
# Functions the simulator does not model: their state reads OFF and cannot be switched on.
UNMODELLED_STATES = ("AM", "FM", "PM", "FSKey", "PWM", "SWEep", "VOLTage:CONCurrent", "FREQuency:CONCurrent")

Handler = Callable[[list[int], list[str]], "str | None"]


class SimulatedAFG3000:
    """The AFG3022C behind a SCPI parser; `drive_channel` is wired to the plant's amplifier."""

    def __init__(
        self, plant: Plant | None, *, drive_channel: int = 1, serial: str = "C012345", firmware: str = "3.1.2"
    ) -> None:
        self._plant = plant
        self.drive_channel = drive_channel
        self.channels = {n: ChannelState() for n in CHANNELS}
        self._trigger_s: float | None = None  # bench time of the last *TRG
        self._reset_trigger()
        self.scpi = ScpiDevice(
            f"TEKTRONIX,AFG3022C,{serial},SCPI:99.0 FV:{firmware}",
            reset=self.reset,
            trigger=self.trigger,
            power_on_esr=ESR_PON,
        )
        for pattern, write, query in self._commands():
            self.scpi.add(pattern, write=write, query=query)

    def handle_line(self, line: str) -> str | None:
        """Execute one SCPI message line; return the reply line or None.

        A `reset` fault that fired since the last line is applied first (the defaults, as
        after a power glitch). A change of frequency or phase restarts the channel's phase
        at 0 now; a change of shape, levels or duty keeps it running, so with the output
        on the new shape appears at once at the running phase, as on the real generator.
        """
        if self._plant is not None and self._plant.faults.take_reset("function_generator"):
            self.reset()
        before = {n: (ch.frequency_hz, ch.phase_rad) for n, ch in self.channels.items()}
        reply = self.scpi.handle_line(line)
        for n, ch in self.channels.items():
            if before.get(n) != (ch.frequency_hz, ch.phase_rad):
                ch.phase_origin_s = self._now_s()
        self._report()
        return reply

    def reset(self) -> None:
        """*RST: the manual's default setup on both channels (50 ohm load setting, output off,
        1 MHz 1 Vpp sine, limits +-5 V) and the trigger system's defaults."""
        self.channels = {n: ChannelState(phase_origin_s=self._now_s()) for n in CHANNELS}
        self._reset_trigger()

    def _now_s(self) -> float:
        return self._plant.time_s if self._plant is not None else 0.0

    def trigger(self) -> None:
        """*TRG or TRIGger[:SEQuence][:IMMediate]: start a triggered burst now."""
        self._trigger_s = self._plant.time_s if self._plant is not None else 0.0

    def _reset_trigger(self) -> None:
        self.trigger_source = "TIM"
        self.trigger_timer_s = 1e-3
        self.trigger_slope = "POS"
        self.output_trigger_mode = "TRIG"
        self._trigger_s = None

    def _report(self) -> None:
        if self._plant is None:
            return
        ch = self.channels[self.drive_channel]
        timer_s = self.trigger_timer_s if self.trigger_source == "TIM" else None
        self._plant.set_generator(ch.offset_v, ch.output_on, ch.load_ohm, ch.waveform(timer_s, self._trigger_s))

    def _channel(self, suffixes: list[int]) -> ChannelState:
        number = suffixes[0]
        if number not in self.channels:
            raise ScpiError(-114, f"channel {number} (the AFG3022C has 1 and 2)")
        return self.channels[number]

    # ---- the command table -----------------------------------------------------------
    def _commands(self) -> list[tuple[str, Handler | None, Handler | None]]:
        src = "[SOURce#:]"
        level = f"{src}VOLTage[:LEVel][:IMMediate]"
        freq_write, freq_query = self._number("frequency_hz", self._frequency_span, _HZ, set_=_set_frequency)
        table: list[tuple[str, Handler | None, Handler | None]] = [
            ("OUTPut#[:STATe]", *self._flag("output_on")),
            ("OUTPut#:IMPedance", self._set_impedance, self._get_impedance),
            ("OUTPut#:POLarity", *self._word("inverted", ("NORMal", "INVerted"), true_word="INV")),
            ("OUTPut:TRIGger:MODE", self._set_output_trigger_mode, lambda s, p: self.output_trigger_mode),
            (f"{src}FUNCtion[:SHAPe]", self._set_shape, self._channel_query(lambda ch: ch.shape)),
            (
                f"{src}FUNCtion:RAMP:SYMMetry",
                *self._number("ramp_symmetry_pct", lambda ch: (0.0, 100.0), _PCT, fmt=format_nr2),
            ),
            (f"{src}FREQuency[:CW]", freq_write, freq_query),
            (f"{src}FREQuency:FIXed", freq_write, freq_query),
            (f"{src}FREQuency:MODE", self._set_frequency_mode, lambda s, p: "CW"),
            (f"{level}[:AMPLitude]", self._set_amplitude, self._get_amplitude),
            (f"{level}:OFFSet", *self._number("offset_v", self._offset_span, _VOLT, set_=_set_offset)),
            (f"{level}:HIGH", self._set_high_low(high=True), self._channel_query(lambda ch: format_nr3(_high(ch)))),
            (f"{level}:LOW", self._set_high_low(high=False), self._channel_query(lambda ch: format_nr3(_low(ch)))),
            (f"{src}VOLTage:UNIT", self._set_unit, self._channel_query(lambda ch: ch.unit)),
            (f"{src}VOLTage:LIMit:HIGH", *self._number("limit_high_v", _limit_span, _VOLT, set_=_set_limit_high)),
            (f"{src}VOLTage:LIMit:LOW", *self._number("limit_low_v", _limit_span, _VOLT, set_=_set_limit_low)),
            (f"{src}PHASe[:ADJust]", self._set_phase, self._channel_query(lambda ch: format_nr3(ch.phase_rad))),
            (
                f"{src}PULSe:DCYCle",
                *self._number("pulse_duty_pct", _duty_span, _PCT, set_=_set_duty, fmt=format_nr2),
            ),
            (f"{src}PULSe:WIDTh", *self._number("pulse_width", lambda ch: ch.width_range_s(), _S, set_=_set_width)),
            (f"{src}PULSe:PERiod", *self._number("period_s", _period_span, _S, set_=_set_period)),
            (f"{src}PULSe:DELay", *self._number("pulse_delay_s", lambda ch: (0.0, ch.period_s), _S)),
            (f"{src}PULSe:HOLD", *self._word("pulse_hold", ("WIDTh", "DUTY"))),
            (f"{src}PULSe:TRANsition[:LEADing]", *self._number("pulse_lead_s", _transition_span, _S)),
            (f"{src}PULSe:TRANsition:TRAiling", *self._number("pulse_trail_s", _transition_span, _S)),
            (f"{src}BURSt[:STATe]", self._set_burst_state, self._channel_query(lambda ch: _bool(ch.burst_on))),
            (f"{src}BURSt:MODE", *self._word("burst_mode", ("TRIGgered", "GATed"))),
            (f"{src}BURSt:NCYCles", self._set_burst_cycles, self._channel_query(_burst_cycles_reply)),
            (f"{src}BURSt:TDELay", *self._number("burst_delay_s", lambda ch: (0.0, BURST_DELAY_MAX_S), _S)),
            ("TRIGger[:SEQuence]:SOURce", *self._global_word("trigger_source", ("TIMer", "EXTernal"))),
            ("TRIGger[:SEQuence]:SLOPe", *self._global_word("trigger_slope", ("POSitive", "NEGative"))),
            ("TRIGger[:SEQuence]:TIMer", self._set_trigger_timer, lambda s, p: format_nr3(self.trigger_timer_s)),
            ("TRIGger[:SEQuence][:IMMediate]", self._trigger_now, None),
            ("SYSTem:VERSion", None, lambda s, p: SCPI_VERSION),
            ("SYSTem:BEEPer[:IMMediate]", lambda s, p: None, None),
        ]
        for name in UNMODELLED_STATES:
            pattern = f"{src}{name}[:STATe]" if name != "SWEep" else f"{src}SWEep:STATe"
            table.append((pattern, *self._unmodelled(name)))
        return table

    # ---- handler factories -----------------------------------------------------------
    def _channel_query(self, read: Callable[[ChannelState], str]) -> Handler:
        def query(suffixes: list[int], params: list[str]) -> str:
            ch = self._channel(suffixes)
            expect_count(params, 0)
            return read(ch)

        return query

    def _flag(self, name: str) -> tuple[Handler, Handler]:
        def write(suffixes: list[int], params: list[str]) -> None:
            ch = self._channel(suffixes)
            expect_count(params, 1)
            setattr(ch, name, parse_bool(params[0]))

        return write, self._channel_query(lambda ch: _bool(getattr(ch, name)))

    def _word(self, name: str, words: tuple[str, ...], true_word: str | None = None) -> tuple[Handler, Handler]:
        """A character setting; with `true_word` it is stored as a bool (True = that word)."""
        shorts = [parse_choice(w, words) for w in words]

        def write(suffixes: list[int], params: list[str]) -> None:
            ch = self._channel(suffixes)
            expect_count(params, 1)
            word = parse_choice(params[0], words)
            setattr(ch, name, word == true_word if true_word else word)

        def read(ch: ChannelState) -> str:
            value = getattr(ch, name)
            if true_word is None:
                return str(value)
            return true_word if value else next(s for s in shorts if s != true_word)

        return write, self._channel_query(read)

    def _global_word(self, name: str, words: tuple[str, ...]) -> tuple[Handler, Handler]:
        def write(suffixes: list[int], params: list[str]) -> None:
            expect_count(params, 1)
            setattr(self, name, parse_choice(params[0], words))

        def query(suffixes: list[int], params: list[str]) -> str:
            expect_count(params, 0)
            return str(getattr(self, name))

        return write, query

    def _number(
        self,
        name: str,
        span: Callable[[ChannelState], tuple[float, float]],
        units: dict[str, float],
        *,
        set_: Callable[[ChannelState, float], None] | None = None,
        fmt: Callable[[float], str] = format_nr3,
    ) -> tuple[Handler, Handler]:
        """A numeric setting with MINimum/MAXimum, a range from the channel's state, and an
        optional coupled setter; the query also takes MINimum or MAXimum."""

        def write(suffixes: list[int], params: list[str]) -> None:
            ch = self._channel(suffixes)
            expect_count(params, 1)
            low, high = span(ch)
            value = parse_number(params[0], minimum=low, maximum=high, units=units)
            if set_ is not None:
                set_(ch, value)
            else:
                setattr(ch, name, value)

        def query(suffixes: list[int], params: list[str]) -> str:
            ch = self._channel(suffixes)
            if len(params) > 1:
                raise ScpiError(-108, f"expected at most 1 parameter, got {params!r}")
            if params:
                word = parse_choice(params[0], ("MINimum", "MAXimum"))
                return fmt(span(ch)[0 if word == "MIN" else 1])
            return fmt(_read(ch, name))

        return write, query

    def _unmodelled(self, name: str) -> tuple[Handler, Handler]:
        def write(suffixes: list[int], params: list[str]) -> None:
            self._channel(suffixes)
            expect_count(params, 1)
            if parse_bool(params[0]):
                raise ScpiError(-221, f"{name} is not modelled by the simulator; it stays OFF")

        return write, self._channel_query(lambda ch: "0")

    # ---- handlers with coupling ----------------------------------------------------------
    def _set_impedance(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        ch.load_ohm = parse_number(params[0], minimum=1.0, maximum=10_000.0, infinity=math.inf, units=_OHM)
        # The programmed values stay as they are where they fit the new setting.
        ch.limit_high_v = min(ch.limit_high_v, ch.peak_v())
        ch.limit_low_v = max(ch.limit_low_v, -ch.peak_v())
        ch.fit_levels()
        ch.keep_unit_usable()

    def _get_impedance(self, suffixes: list[int], params: list[str]) -> str:
        ch = self._channel(suffixes)
        expect_count(params, 0)
        return format_nr3(HIGH_Z_REPLY_OHM if math.isinf(ch.load_ohm) else ch.load_ohm)

    def _set_shape(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        shape = parse_choice(params[0], SHAPE_WORDS)
        ch.set_shape("USER1" if shape == "USER" else shape)

    def _set_frequency_mode(self, suffixes: list[int], params: list[str]) -> None:
        self._channel(suffixes)
        expect_count(params, 1)
        if parse_choice(params[0], ("CW", "FIXed", "SWEep")) == "SWE":
            raise ScpiError(-221, "frequency sweep is not modelled by the simulator")

    def _frequency_span(self, ch: ChannelState) -> tuple[float, float]:
        return ch.frequency_range_hz()

    def _offset_span(self, ch: ChannelState) -> tuple[float, float]:
        half = ch.swing_vpp / 2.0
        return max(-ch.peak_v(), ch.limit_low_v) + half, min(ch.peak_v(), ch.limit_high_v) - half

    def _set_amplitude(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        low_vpp, high_vpp = ch.amplitude_range_vpp()
        word = params[0].strip().upper()
        if word in ("MIN", "MINIMUM", "MAX", "MAXIMUM"):
            top = min(ch.peak_v(), ch.limit_high_v) - ch.offset_v
            bottom = ch.offset_v - max(-ch.peak_v(), ch.limit_low_v)
            vpp = low_vpp if word.startswith("MIN") else min(high_vpp, 2.0 * min(top, bottom))
        else:
            number, suffix = split_number_unit(params[0])
            unit, scale = _AMPLITUDE_UNITS.get(suffix, (None, 0.0)) if suffix else (ch.unit, 1.0)
            if unit is None:
                raise ScpiError(-104, f"unit {suffix!r} not accepted for an amplitude")
            vpp = ch.to_vpp(number * scale, unit)
        if not (low_vpp - 1e-12 <= vpp <= high_vpp + 1e-12):
            raise ScpiError(-222, f"amplitude {vpp:g} Vpp outside [{low_vpp:g}, {high_vpp:g}] Vpp")
        ch.check_levels(vpp, ch.offset_v)
        ch.amplitude_vpp = vpp

    def _get_amplitude(self, suffixes: list[int], params: list[str]) -> str:
        ch = self._channel(suffixes)
        expect_count(params, 0)
        return format_nr3(round(ch.from_vpp(ch.amplitude_vpp, ch.unit), 9))

    def _set_high_low(self, *, high: bool) -> Handler:
        def write(suffixes: list[int], params: list[str]) -> None:
            ch = self._channel(suffixes)
            expect_count(params, 1)
            peak = ch.peak_v()
            value = parse_number(params[0], minimum=-peak, maximum=peak, units=_VOLT)
            top, bottom = (value, _low(ch)) if high else (_high(ch), value)
            low_vpp, high_vpp = ch.amplitude_range_vpp()
            if not (low_vpp - 1e-12 <= top - bottom <= high_vpp + 1e-12):
                raise ScpiError(-222, f"HIGH {top:g} V and LOW {bottom:g} V give an amplitude out of range")
            ch.check_levels(top - bottom, (top + bottom) / 2.0)
            ch.amplitude_vpp, ch.offset_v = top - bottom, (top + bottom) / 2.0

        return write

    def _set_unit(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        unit = parse_choice(params[0], ("VPP", "VRMS", "DBM"))
        if not ch.unit_available(unit):
            raise ScpiError(-221, f"unit {unit} is not available for {ch.shape} at this load setting")
        ch.unit = unit

    def _set_phase(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        word = params[0].strip().upper()
        if word in ("MIN", "MINIMUM", "MAX", "MAXIMUM"):
            ch.phase_rad = -math.pi if word.startswith("MIN") else math.pi
            return
        value, suffix = split_number_unit(params[0])
        if suffix not in ("", "RAD", "DEG"):
            raise ScpiError(-104, f"unit {suffix!r} not accepted for a phase")
        phase = math.radians(value) if suffix == "DEG" else value
        if not (-math.pi - 1e-12 <= phase <= math.pi + 1e-12):
            raise ScpiError(-222, f"phase {params[0]!r} outside -180..+180 degrees")
        ch.phase_rad = phase

    def _set_burst_state(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        on = parse_bool(params[0])
        if on and ch.shape in NO_BURST_SHAPES:
            raise ScpiError(-221, f"no burst with the {ch.shape} shape")
        ch.burst_on = on

    def _set_burst_cycles(self, suffixes: list[int], params: list[str]) -> None:
        ch = self._channel(suffixes)
        expect_count(params, 1)
        value = parse_number(params[0], minimum=1, maximum=BURST_MAX_CYCLES, infinity=math.inf)
        ch.burst_cycles = value if math.isinf(value) else float(round(value))

    def _set_trigger_timer(self, suffixes: list[int], params: list[str]) -> None:
        expect_count(params, 1)
        self.trigger_timer_s = parse_number(
            params[0], minimum=TRIGGER_TIMER_RANGE_S[0], maximum=TRIGGER_TIMER_RANGE_S[1], units=_S
        )

    def _set_output_trigger_mode(self, suffixes: list[int], params: list[str]) -> None:
        expect_count(params, 1)
        self.output_trigger_mode = parse_choice(params[0], ("TRIGger", "SYNC"))

    def _trigger_now(self, suffixes: list[int], params: list[str]) -> None:
        expect_count(params, 0)
        self.trigger()


# ---- coupled setters and ranges (module functions: no instrument state beyond the channel) ----
def _bool(value: bool) -> str:
    return "1" if value else "0"


def _read(ch: ChannelState, name: str) -> float:
    if name == "pulse_width":
        return ch.pulse_width_s()
    return float(getattr(ch, name))


def _high(ch: ChannelState) -> float:
    return ch.offset_v + ch.swing_vpp / 2.0


def _low(ch: ChannelState) -> float:
    return ch.offset_v - ch.swing_vpp / 2.0


def _set_frequency(ch: ChannelState, value: float) -> None:
    ch.set_frequency(value)


def _set_offset(ch: ChannelState, value: float) -> None:
    ch.check_levels(ch.amplitude_vpp, value)
    ch.offset_v = value


def _limit_span(ch: ChannelState) -> tuple[float, float]:
    return -ch.peak_v(), ch.peak_v()


def _set_limit_high(ch: ChannelState, value: float) -> None:
    if not value > ch.limit_low_v:
        raise ScpiError(-222, f"LIMit:HIGH {value:g} V not above LIMit:LOW {ch.limit_low_v:g} V")
    ch.limit_high_v = value
    ch.fit_levels()  # the limit clamps the programmed levels


def _set_limit_low(ch: ChannelState, value: float) -> None:
    if not value < ch.limit_high_v:
        raise ScpiError(-222, f"LIMit:LOW {value:g} V not below LIMit:HIGH {ch.limit_high_v:g} V")
    ch.limit_low_v = value
    ch.fit_levels()


def _duty_span(ch: ChannelState) -> tuple[float, float]:
    low_s, high_s = ch.width_range_s()
    return max(0.001, 100.0 * low_s / ch.period_s), min(99.999, 100.0 * high_s / ch.period_s)


def _set_duty(ch: ChannelState, value: float) -> None:
    ch.pulse_duty_pct = value
    ch.pulse_lead_s = min(ch.pulse_lead_s, max(ch.transition_max_s(), MIN_TRANSITION_S))
    ch.pulse_trail_s = min(ch.pulse_trail_s, max(ch.transition_max_s(), MIN_TRANSITION_S))


def _set_width(ch: ChannelState, value: float) -> None:
    _set_duty(ch, 100.0 * value / ch.period_s)


def _period_span(ch: ChannelState) -> tuple[float, float]:
    low_hz, high_hz = FREQUENCY_RANGE_HZ["PULS"] or (1e-3, 12.5e6)
    return 1.0 / high_hz, 1.0 / low_hz


def _set_period(ch: ChannelState, value: float) -> None:
    low_hz, high_hz = ch.frequency_range_hz()
    if not (low_hz <= 1.0 / value <= high_hz):
        raise ScpiError(-222, f"period {value:g} s is outside the {ch.shape} frequency range")
    ch.set_frequency(1.0 / value)


def _transition_span(ch: ChannelState) -> tuple[float, float]:
    return MIN_TRANSITION_S, max(ch.transition_max_s(), MIN_TRANSITION_S)


def _burst_cycles_reply(ch: ChannelState) -> str:
    return format_nr3(HIGH_Z_REPLY_OHM if math.isinf(ch.burst_cycles) else ch.burst_cycles)
