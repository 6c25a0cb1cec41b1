"""Tektronix AFG3000-series function generator as the HV amplifier's input: DC or a waveform.

The amplifier's input is high-Z. The generator's default load setting is 50 ohm, and
with that setting it doubles its real output so that a matched 50 ohm load would see
the programmed value: into the amplifier a 3 kV target becomes 6 kV. So the driver
sets `OUTPut<n>:IMPedance INFinity`, reads it back and refuses to go on unless it
reads high-Z; it clamps the level in hardware with `LIMit:HIGH` = V_max / gain; and it
forgets its configuration on `*RST` (which restores 50 ohm) so that no level can be
set until `configure_dc` has run again. Enabling the output re-reads the load setting
too, in case the instrument was reset behind the driver's back (power cycle, front
panel).

Waveforms (`configure_waveform(WaveformSetup)`): sine, square (50 % duty: the `SQU` shape;
another duty, or any burst: the `PULSe` shape with `PULSe:DCYCle`, since the AFG3000's
square has a fixed 50 % duty and its pulse rests at the low level between bursts) and ramp
(`FUNCtion:RAMP:SYMMetry`, 50 % = a triangle), given by their low and high levels
(`VOLTage:LEVel:IMMediate:LOW|HIGH`, both in [0, LIMit:HIGH]: the amplifier is
positive-only), continuous or as triggered bursts of N cycles (`BURSt:MODE TRIGgered`,
`BURSt:NCYCles`, trigger source EXTernal so that only `trigger_burst()`,
`TRIGger:SEQuence:IMMediate`, starts one; nothing drives the external input). A sine starts
at phase -90 degrees, so it starts, and rests between bursts, at its low level.

Switching between DC and a waveform, or between two waveforms, never makes a spike: with
the output on, a real AFG changes shape at once at the running phase and with the old
amplitude and offset (a held 2 V DC followed by `FUNCtion SQUare` is a square around 2 V
until the levels follow). So every switch first turns the output off and reads it back
off, parks the channel at DC 0 V, then programs the new shape and levels, reads every
setting back, and leaves the output off: the caller turns it on (`set_output(True)`) only
once the HV has settled, e.g. after the guard has verified HV off.

`verify_configuration()` reads back what the driver set (load setting, limits, shape,
levels, frequency, output state) and raises InstrumentError, after sending output off, on
any difference: an instrument that reset mid-test (power glitch, front panel: *RST's 50
ohm, sine, output off) is caught there, and the driver stays unconfigured so that nothing
can switch the output on again until the run configures it anew.

The generic SCPI reply parsers and number formatting live in `dea_bench.drivers.scpi`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from dea_bench.core.errors import InstrumentError, LimitError
from dea_bench.drivers.scpi import (
    Identity,
    format_number,
    parse_bool_reply,
    parse_error_reply,
    parse_float_reply,
    parse_idn,
)
from dea_bench.drivers.transport import Transport

log = logging.getLogger(__name__)
T = TypeVar("T")

# The AFG3000 answers `OUTPut:IMPedance?` with 9.9E+37 for INFinity (SCPI's +infinity).
HIGH_Z_REPLY_MIN_OHM = 9.9e37
# The AFG3000's DC offset range into a high-Z setting, V.
MAX_LEVEL_HIGH_Z_V = 10.0
# Read-back of a level or limit may differ by the generator's 1 mV resolution.
LEVEL_TOLERANCE_V = 1e-3
# The error queue of an AFG3000 holds at most 32 entries; more reads mean a garbled queue.
ERROR_QUEUE_MAX = 32
# Read-back of a frequency may differ by the instrument's resolution, relative.
FREQUENCY_TOLERANCE = 1e-6
# Read-back of a duty cycle or ramp symmetry, percent.
PERCENT_TOLERANCE = 1e-3
# The waveform shapes this driver programs (what `WaveformSetup.shape` accepts).
WAVE_SHAPES = ("SIN", "SQU", "RAMP")
# The AFG3022C's frequency ranges for them, Hz (PULSe, used for a square, from 1 mHz).
FREQUENCY_RANGE_HZ = {"SIN": (1e-6, 25e6), "SQU": (1e-6, 12.5e6), "PULS": (1e-3, 12.5e6), "RAMP": (1e-6, 250e3)}
# The smallest swing the AFG3000 programs into high-Z, Vpp (10 mVpp into 50 ohm).
MIN_SWING_HIGH_Z_VPP = 0.02
# The pulse duty cycles the AFG3000 accepts at low frequencies, percent.
DUTY_RANGE_PCT = (0.001, 99.999)
# Triggered burst lengths, cycles.
BURST_CYCLES_RANGE = (1, 1_000_000)
# The start phase of a sine: at its low level.
SINE_START_PHASE_RAD = -math.pi / 2.0


@dataclass(frozen=True)
class WaveformSetup:
    """A periodic output between two levels, V at the generator (the amplifier multiplies by its gain).

    `shape`: "SIN", "SQU" or "RAMP". `low_v` < `high_v`, both in [0, the configured limit].
    `duty_pct`: the square's fraction of the period at `high_v` (SQU only). `symmetry_pct`:
    the ramp's fraction of the period rising (RAMP only; 50 = a triangle, 100 = a sawtooth).
    `burst_cycles`: None for a continuous output, N for bursts of N cycles, each started by
    `AFG3000.trigger_burst()`; between bursts the output rests at `low_v`.
    """

    shape: str
    frequency_hz: float
    low_v: float
    high_v: float
    duty_pct: float = 50.0
    symmetry_pct: float = 50.0
    burst_cycles: int | None = None

    @property
    def instrument_shape(self) -> str:
        """The AFG3000 shape that makes it: SQU only for a continuous 50 % square, else PULS."""
        if self.shape == "SQU" and (self.duty_pct != 50.0 or self.burst_cycles is not None):
            return "PULS"
        return self.shape

    @property
    def peak_v(self) -> float:
        """The highest level the waveform reaches, V (checked against LIMit:HIGH before sending)."""
        return self.high_v

    def problems(self, limit_high_v: float) -> list[str]:
        """What makes this setup unsendable under a hardware limit of `limit_high_v` V (empty: none)."""
        found = []
        if self.shape not in WAVE_SHAPES:
            found.append(f"shape {self.shape!r} is not one of {', '.join(WAVE_SHAPES)}")
            return found
        low_hz, high_hz = FREQUENCY_RANGE_HZ[self.instrument_shape]
        if not (low_hz <= self.frequency_hz <= high_hz):
            found.append(f"frequency {self.frequency_hz!r} Hz is outside [{low_hz:g}, {high_hz:g}] Hz")
        if not (0.0 <= self.low_v <= limit_high_v):
            found.append(f"low level {self.low_v!r} V is outside [0, {limit_high_v}] V")
        if not (0.0 <= self.high_v <= limit_high_v):
            found.append(f"peak {self.high_v!r} V is outside [0, {limit_high_v}] V (LIMit:HIGH)")
        if not (self.high_v - self.low_v >= MIN_SWING_HIGH_Z_VPP):
            found.append(
                f"high {self.high_v!r} V must exceed low {self.low_v!r} V by at least {MIN_SWING_HIGH_Z_VPP} V "
                "(a constant level is a DC setpoint)"
            )
        if self.shape == "SQU" and not (DUTY_RANGE_PCT[0] <= self.duty_pct <= DUTY_RANGE_PCT[1]):
            found.append(f"duty cycle {self.duty_pct!r} % is outside {DUTY_RANGE_PCT[0]}..{DUTY_RANGE_PCT[1]} %")
        if self.shape == "RAMP" and not (0.0 <= self.symmetry_pct <= 100.0):
            found.append(f"ramp symmetry {self.symmetry_pct!r} % is outside 0..100 %")
        low_n, high_n = BURST_CYCLES_RANGE
        cycles = self.burst_cycles
        whole = isinstance(cycles, int) and not isinstance(cycles, bool)
        if cycles is not None and not (whole and low_n <= cycles <= high_n):
            found.append(f"burst of {cycles!r} cycles is outside {low_n}..{high_n}")
        return found


class AFG3000:
    """One channel of a Tektronix AFG3000 (e.g. AFG3022C): a DC level or a waveform, in volts."""

    def __init__(self, transport: Transport, channel: int = 1, name: str = "function generator") -> None:
        if channel not in (1, 2):
            raise LimitError(f"function generator channel {channel!r} is not 1 or 2")
        self._transport = transport
        self.channel = channel
        self.name = name
        self.identity: Identity | None = None
        self.configured = False
        self.limit_high_v: float | None = None
        self.waveform: WaveformSetup | None = None  # None: DC (set_level_v); else the waveform set
        self._level_v: float | None = None  # the DC level last set, V
        self._output_on = False  # what the driver last commanded

    # -- identity and reset -------------------------------------------------------

    def identify(self) -> Identity:
        """Ask `*IDN?` and refuse anything but a Tektronix AFG3000-series generator."""
        identity = self._ask("*IDN?", parse_idn)
        if identity.manufacturer.upper() != "TEKTRONIX" or not identity.model.upper().startswith("AFG3"):
            raise InstrumentError(
                f"{self.name}: *IDN? says {identity.manufacturer},{identity.model}: this driver is "
                "for the Tektronix AFG3000 series only (its load-setting and limit commands are "
                "not verified on other generators)"
            )
        self.identity = identity
        log.info("%s: %s %s serial %s firmware %s", self.name, *vars(identity).values())
        return identity

    def reset(self) -> None:
        """Send `*RST` (restores 50 ohm, output off, level 0) and wait for it; unconfigures."""
        self.configured = False  # *RST restores the 50 ohm setting: the trap is armed again
        self.limit_high_v = None
        self.waveform = None
        self._output_on = False
        self._transport.write("*RST")
        reply = self._query("*OPC?")
        if reply.strip() != "1":
            raise InstrumentError(f"{self.name}: garbled reply to '*OPC?' after *RST: {reply!r}")

    # -- configuration ------------------------------------------------------------

    def configure_dc(self, limit_high_v: float) -> None:
        """Configure a DC output into high-Z, clamped to [0, limit_high_v] V, output off, level 0.

        The low limit is 0 V, not a negative margin: the amplifier is positive-only, so no
        negative input is ever wanted, and level 0 still lies inside [LOW, HIGH].
        Raises InstrumentError (output left off) if the load setting does not read back
        high-Z, a read-back differs, or the error queue holds anything.
        """
        if not (0.0 < limit_high_v <= MAX_LEVEL_HIGH_Z_V):
            raise LimitError(f"{self.name}: limit_high_v {limit_high_v!r} V is outside (0, {MAX_LEVEL_HIGH_Z_V}] V")
        self.configured = False
        self.limit_high_v = None
        self.waveform = None
        self._output_on = False
        ch = self.channel
        write = self._transport.write
        write("*CLS")
        write(f"OUTPut{ch}:STATe OFF")
        write(f"OUTPut{ch}:IMPedance INFinity")
        self._require_high_z(f"OUTPut{ch}:IMPedance INFinity")
        write(f"SOURce{ch}:VOLTage:LIMit:HIGH {format_number(limit_high_v)}")
        write(f"SOURce{ch}:VOLTage:LIMit:LOW 0")
        write(f"SOURce{ch}:FUNCtion:SHAPe DC")
        write(f"SOURce{ch}:VOLTage:LEVel:IMMediate:OFFSet 0")
        problems = self._check_readbacks(limit_high_v)
        problems += [f"error {code}, {message!r}" for code, message in self.read_errors()]
        if problems:
            raise InstrumentError(
                f"{self.name}: configure_dc({limit_high_v!r}) failed, output left off: " + "; ".join(problems)
            )
        self.limit_high_v = limit_high_v
        self._level_v = 0.0
        self.configured = True
        log.info("%s: channel %d DC into high-Z, limit [0, %g] V", self.name, ch, limit_high_v)

    def _check_readbacks(self, limit_high_v: float) -> list[str]:
        ch = self.channel
        problems = []
        expected = (
            (f"SOURce{ch}:VOLTage:LIMit:HIGH?", limit_high_v),
            (f"SOURce{ch}:VOLTage:LIMit:LOW?", 0.0),
            (f"SOURce{ch}:VOLTage:LEVel:IMMediate:OFFSet?", 0.0),
        )
        for command, want in expected:
            got = self._ask(command, parse_float_reply)
            if not (abs(got - want) <= LEVEL_TOLERANCE_V):
                problems.append(f"{command} reads {got!r}, expected {want!r}")
        shape = self._query(f"SOURce{ch}:FUNCtion:SHAPe?").strip().upper()
        if shape != "DC":
            problems.append(f"SOURce{ch}:FUNCtion:SHAPe? reads {shape!r}, expected 'DC'")
        return problems

    def load_impedance_ohm(self) -> float:
        """Read the load setting in ohm (9.9e37 means INFinity, i.e. high-Z)."""
        command = f"OUTPut{self.channel}:IMPedance?"
        reply = self._query(command)
        if reply.strip().upper() in ("INF", "INFINITY"):  # accepted spelling of high-Z too
            return math.inf
        return self._parse(reply, command, parse_float_reply)

    def _require_high_z(self, after: str) -> None:
        impedance_ohm = self.load_impedance_ohm()
        if not (impedance_ohm >= HIGH_Z_REPLY_MIN_OHM):
            self.configured = False
            raise InstrumentError(
                f"{self.name}: load setting reads {impedance_ohm:g} ohm after {after!r}, not high-Z "
                f"(>= {HIGH_Z_REPLY_MIN_OHM:g}): the amplifier's input is high-Z, so it would see "
                "twice the programmed level; refusing"
            )

    def read_errors(self) -> list[tuple[int, str]]:
        """Drain `SYSTem:ERRor?` until `0,...`; return every (code, message) found."""
        errors: list[tuple[int, str]] = []
        for _ in range(ERROR_QUEUE_MAX + 1):
            code, message = self._ask("SYSTem:ERRor?", parse_error_reply)
            if code == 0:
                return errors
            errors.append((code, message))
        raise InstrumentError(f"{self.name}: error queue did not empty after {ERROR_QUEUE_MAX + 1} reads: {errors!r}")

    def _raise_errors(self, after: str) -> None:
        errors = self.read_errors()
        if errors:
            listed = "; ".join(f"error {code}, {message!r}" for code, message in errors)
            raise InstrumentError(f"{self.name}: after {after!r}: {listed}")

    # -- level and output ---------------------------------------------------------

    def set_level_v(self, level_v: float) -> None:
        """Set the DC level in V (float, 0 to limit_high_v); refused before configure_dc."""
        if not self.configured or self.limit_high_v is None:
            raise InstrumentError(
                f"{self.name}: not configured for DC into high-Z: call configure_dc() first "
                "(again after any *RST); nothing sent"
            )
        if not (0.0 <= level_v <= self.limit_high_v):
            raise LimitError(f"{self.name}: level {level_v!r} V is outside [0, {self.limit_high_v}] V; nothing sent")
        if self.waveform is not None:
            raise InstrumentError(
                f"{self.name}: the channel is set to a {self.waveform.shape} waveform, not DC: call "
                "configure_dc() (through output off) before a DC level; nothing sent"
            )
        command = self._offset_command(level_v)
        self._transport.write(command)
        self._raise_errors(command)
        self._level_v = level_v

    def level_v(self) -> float:
        """Read the DC level (the offset) in V."""
        return self._ask(f"SOURce{self.channel}:VOLTage:LEVel:IMMediate:OFFSet?", parse_float_reply)

    def set_output(self, on: bool) -> None:
        """Switch the channel's output on or off; on needs configure_dc and a high-Z read-back."""
        command = f"OUTPut{self.channel}:STATe {'ON' if on else 'OFF'}"
        if on:
            if not self.configured:
                raise InstrumentError(f"{self.name}: not configured: call configure_dc() before output on")
            self._require_high_z("a check before output on")
        self._output_on = on
        self._transport.write(command)
        self._raise_errors(command)

    def output_enabled(self) -> bool:
        """Read whether the channel's output is on."""
        return self._ask(f"OUTPut{self.channel}:STATe?", parse_bool_reply)

    # -- waveforms ----------------------------------------------------------------

    def configure_waveform(self, setup: WaveformSetup) -> None:
        """Program `setup` through 0 V: output off (read back), DC 0 V, the new shape, levels,
        frequency, duty or symmetry, burst, every setting read back; the output is left off.

        Needs configure_dc first (the high-Z load setting and LIMit:HIGH it sets, re-read
        here). LimitError, nothing sent, for a setup outside [0, LIMit:HIGH] or the AFG's
        ranges; InstrumentError (output left off) for a read-back that differs or an error.
        """
        if not self.configured or self.limit_high_v is None:
            raise InstrumentError(
                f"{self.name}: not configured for high-Z: call configure_dc() first (again after any *RST); "
                "nothing sent"
            )
        problems = setup.problems(self.limit_high_v)
        if problems:
            raise LimitError(f"{self.name}: waveform refused, nothing sent: " + "; ".join(problems))
        self._park_at_zero()
        self.configured = False  # until every read-back agrees
        self.waveform = None
        ch = self.channel
        write = self._transport.write
        shape = setup.instrument_shape
        write(f"SOURce{ch}:FUNCtion:SHAPe {shape}")
        if setup.burst_cycles is None:
            write(f"SOURce{ch}:BURSt:STATe OFF")
        write(f"SOURce{ch}:FREQuency:FIXed {format_number(setup.frequency_hz)}")
        self._write_levels(setup.low_v, setup.high_v)
        if shape == "PULS":
            write(f"SOURce{ch}:PULSe:DCYCle {format_number(setup.duty_pct)}")
        if shape == "RAMP":
            write(f"SOURce{ch}:FUNCtion:RAMP:SYMMetry {format_number(setup.symmetry_pct)}")
        write(f"SOURce{ch}:PHASe:ADJust {format_number(self._start_phase_rad(setup))}")
        if setup.burst_cycles is not None:
            write(f"SOURce{ch}:BURSt:MODE TRIGgered")
            write(f"SOURce{ch}:BURSt:NCYCles {setup.burst_cycles}")
            write("TRIGger:SEQuence:SOURce EXTernal")  # only trigger_burst() starts one
            write(f"SOURce{ch}:BURSt:STATe ON")
        problems = self._waveform_readbacks(setup)
        problems += self._base_readbacks()
        if self.output_enabled():
            problems.append(f"OUTPut{ch}:STATe? reads on, expected off")
        problems += [f"error {code}, {message!r}" for code, message in self.read_errors()]
        if problems:
            self._try_output_off()
            raise InstrumentError(
                f"{self.name}: configure_waveform({setup!r}) failed, output left off: " + "; ".join(problems)
            )
        self.waveform = setup
        self.configured = True
        log.info("%s: channel %d %s into high-Z, output off", self.name, ch, setup)

    def trigger_burst(self) -> None:
        """Start one burst (`TRIGger:SEQuence:IMMediate`); refused unless a burst is configured."""
        if self.waveform is None or self.waveform.burst_cycles is None or not self.configured:
            raise InstrumentError(f"{self.name}: no triggered burst configured; nothing sent")
        command = "TRIGger:SEQuence:IMMediate"
        self._transport.write(command)
        self._raise_errors(command)

    def _park_at_zero(self) -> None:
        """Output off and read back off, then DC 0 V: the resting state every switch goes through."""
        ch = self.channel
        self.output_off()
        if self.output_enabled():
            raise InstrumentError(f"{self.name}: output still reads on after output off; nothing more sent")
        self.waveform = None
        self._transport.write(f"SOURce{ch}:FUNCtion:SHAPe DC")
        self._transport.write(self._offset_command(0.0))
        self._level_v = 0.0

    def _write_levels(self, low_v: float, high_v: float) -> None:
        """Set LOW and HIGH in the order that keeps every intermediate pair valid (low < high,
        both inside the limits): raise HIGH first, or lower LOW first."""
        ch = self.channel
        level = f"SOURce{ch}:VOLTage:LEVel:IMMediate"
        present_high_v = self._ask(f"{level}:HIGH?", parse_float_reply)
        low, high = f"{level}:LOW {format_number(low_v)}", f"{level}:HIGH {format_number(high_v)}"
        for command in (high, low) if high_v >= present_high_v else (low, high):
            self._transport.write(command)

    def _start_phase_rad(self, setup: WaveformSetup) -> float:
        return SINE_START_PHASE_RAD if setup.shape == "SIN" else 0.0

    def _waveform_readbacks(self, setup: WaveformSetup) -> list[str]:
        ch = self.channel
        problems = []
        shape = self._query(f"SOURce{ch}:FUNCtion:SHAPe?").strip().upper()
        if shape != setup.instrument_shape:
            problems.append(f"SOURce{ch}:FUNCtion:SHAPe? reads {shape!r}, expected {setup.instrument_shape!r}")
        level = f"SOURce{ch}:VOLTage:LEVel:IMMediate"
        expected: list[tuple[str, float, float]] = [
            (f"{level}:HIGH?", setup.high_v, LEVEL_TOLERANCE_V),
            (f"{level}:LOW?", setup.low_v, LEVEL_TOLERANCE_V),
            (f"SOURce{ch}:FREQuency:FIXed?", setup.frequency_hz, FREQUENCY_TOLERANCE * setup.frequency_hz),
        ]
        if setup.instrument_shape == "PULS":
            expected.append((f"SOURce{ch}:PULSe:DCYCle?", setup.duty_pct, PERCENT_TOLERANCE))
        if setup.shape == "RAMP":
            expected.append((f"SOURce{ch}:FUNCtion:RAMP:SYMMetry?", setup.symmetry_pct, PERCENT_TOLERANCE))
        for command, want, tolerance in expected:
            got = self._ask(command, parse_float_reply)
            if not (abs(got - want) <= tolerance):
                problems.append(f"{command} reads {got!r}, expected {want!r}")
        phase = self._ask(f"SOURce{ch}:PHASe:ADJust?", parse_float_reply)
        want_rad = self._start_phase_rad(setup)
        # The query answers radians (unverified on hardware: degrees accepted too).
        if not (abs(phase - want_rad) <= 1e-3 or abs(phase - math.degrees(want_rad)) <= 1e-2):
            problems.append(f"SOURce{ch}:PHASe:ADJust? reads {phase!r}, expected {want_rad!r} rad")
        burst_on = self._ask(f"SOURce{ch}:BURSt:STATe?", parse_bool_reply)
        if burst_on != (setup.burst_cycles is not None):
            problems.append(f"SOURce{ch}:BURSt:STATe? reads {'on' if burst_on else 'off'}")
        if setup.burst_cycles is not None:
            mode = self._query(f"SOURce{ch}:BURSt:MODE?").strip().upper()
            if mode not in ("TRIG", "TRIGGERED"):
                problems.append(f"SOURce{ch}:BURSt:MODE? reads {mode!r}, expected 'TRIG'")
            cycles = self._ask(f"SOURce{ch}:BURSt:NCYCles?", parse_float_reply)
            if cycles != setup.burst_cycles:
                problems.append(f"SOURce{ch}:BURSt:NCYCles? reads {cycles!r}, expected {setup.burst_cycles}")
        return problems

    def _base_readbacks(self) -> list[str]:
        """The load setting and the limits configure_dc set."""
        ch = self.channel
        problems = []
        impedance_ohm = self.load_impedance_ohm()
        if not (impedance_ohm >= HIGH_Z_REPLY_MIN_OHM):
            problems.append(f"OUTPut{ch}:IMPedance? reads {impedance_ohm:g} ohm, not high-Z (the 50 ohm trap)")
        assert self.limit_high_v is not None
        for command, want in (
            (f"SOURce{ch}:VOLTage:LIMit:HIGH?", self.limit_high_v),
            (f"SOURce{ch}:VOLTage:LIMit:LOW?", 0.0),
        ):
            got = self._ask(command, parse_float_reply)
            if not (abs(got - want) <= LEVEL_TOLERANCE_V):
                problems.append(f"{command} reads {got!r}, expected {want!r}")
        return problems

    def reset_signs(self) -> list[str]:
        """Read the settings a *RST undoes and the driver's waveform or DC switch does not (the
        load setting, LIMit:HIGH/LOW); return each that differs (empty: they hold)."""
        if self.limit_high_v is None:
            return ["not configured"]
        return self._base_readbacks()

    def verify_configuration(self) -> None:
        """Read back everything this driver set; on any difference send output off, unconfigure,
        and raise InstrumentError naming each difference.

        Checks the load setting (high-Z), LIMit:HIGH/LOW, the shape, the DC level or the
        waveform's levels, frequency, duty, symmetry and burst, and that the output reads
        on exactly when the driver last switched it on. An instrument reset behind the
        driver's back (a power glitch: 50 ohm, sine, output off) fails here; the run then
        ends with HV off, and nothing is energized again until configure_dc runs anew.
        """
        if not self.configured or self.limit_high_v is None:
            raise InstrumentError(f"{self.name}: not configured: nothing to verify")
        ch = self.channel
        problems = self._base_readbacks()
        if self.waveform is not None:
            problems += self._waveform_readbacks(self.waveform)
        else:
            shape = self._query(f"SOURce{ch}:FUNCtion:SHAPe?").strip().upper()
            if shape != "DC":
                problems.append(f"SOURce{ch}:FUNCtion:SHAPe? reads {shape!r}, expected 'DC'")
            level_v = self.level_v()
            if self._level_v is not None and not (abs(level_v - self._level_v) <= LEVEL_TOLERANCE_V):
                problems.append(f"the DC level reads {level_v!r} V, expected {self._level_v!r} V")
        on = self.output_enabled()
        if on != self._output_on:
            problems.append(
                f"OUTPut{ch}:STATe? reads {'on' if on else 'off'}, the driver last switched it "
                f"{'on' if self._output_on else 'off'}"
            )
        if problems:
            self.configured = False
            self._try_output_off()
            raise InstrumentError(
                f"{self.name}: configuration read-back differs (instrument reset or changed behind the "
                "driver's back?); output off sent, configure again before any output: " + "; ".join(problems)
            )

    def _try_output_off(self) -> None:
        try:
            self.output_off()
        except Exception as exc:  # the caller's error says more; make_safe follows
            log.error("%s: output off failed: %s", self.name, exc)

    # -- safety -------------------------------------------------------------------

    def output_off(self) -> None:
        """Send output off, without any check first (the first step of making safe)."""
        self._output_on = False
        self._transport.write(f"OUTPut{self.channel}:STATe OFF")

    def zero_level(self) -> None:
        """Send shape DC, then level 0 V, configured or not (0 lies inside any limits this driver sets).

        DC first whatever this driver believes: a waveform's offset cannot be 0 with
        LIMit:LOW 0 (error -222), and a second session (the watchdog's) does not know that
        the run's session loaded one. The driver is then in DC mode at level 0.
        """
        self.waveform = None
        self._transport.write(f"SOURce{self.channel}:FUNCtion:SHAPe DC")
        self._level_v = 0.0
        self._transport.write(self._offset_command(0.0))

    def make_safe(self) -> None:
        """Output off first, then level 0, then check the output reads off.

        Each step is attempted even if an earlier one raised; idempotent; raises
        InstrumentError listing every failed step.
        """
        failures: list[Exception] = []
        for step in (self.output_off, self.zero_level):
            try:
                step()
            except Exception as exc:  # keep going: the next step matters as much
                log.error("%s: make_safe step %s failed: %s", self.name, step.__name__, exc)
                failures.append(exc)
        try:
            if self.output_enabled():
                failures.append(InstrumentError(f"{self.name}: output still reads on after output off"))
        except Exception as exc:
            failures.append(exc)
        if failures:
            raise InstrumentError(
                f"{self.name}: make_safe incomplete: " + "; ".join(str(exc) for exc in failures)
            ) from failures[0]

    def close(self) -> None:
        """Release the transport (does not make safe)."""
        self._transport.close()

    def _offset_command(self, level_v: float) -> str:
        return f"SOURce{self.channel}:VOLTage:LEVel:IMMediate:OFFSet {format_number(level_v)}"

    def _query(self, command: str) -> str:
        return self._transport.query(command)

    def _ask(self, command: str, parser: Callable[[str, str], T]) -> T:
        return self._parse(self._transport.query(command), command, parser)

    def _parse(self, reply: str, command: str, parser: Callable[[str, str], T]) -> T:
        try:
            return parser(reply, command)
        except InstrumentError as exc:  # add which instrument said it
            raise InstrumentError(f"{self.name}: {exc}") from None
