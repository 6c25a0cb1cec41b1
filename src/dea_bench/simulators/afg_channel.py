"""One AFG3022C output channel: its settings, their ranges and how they couple (no SCPI here).

Every voltage is as programmed, i.e. across the load the channel was told about
(`OUTPut:IMPedance`): the source can swing 20 Vpp open-circuit behind 50 ohm, so into a
load setting of R ohm the programmable range scales by R / (R + 50) (10 Vpp and +-5 V at
the 50 ohm default, 20 Vpp and +-10 V at INFinity). Amplitude and offset share the range:
|offset| + amplitude / 2 stays within the peak, and the output stays inside
`VOLTage:LIMit:LOW..HIGH`. Ranges and defaults are from the AFG3000 series reference
manual (the command descriptions and the default-setup appendix) and the AFG3022C's
specifications; docs/simulators.md lists them with what the simulator does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from dea_bench.simulators.scpi import ScpiError
from dea_bench.simulators.waveform import Waveform

SOURCE_OHM = 50.0
OPEN_CIRCUIT_PEAK_V = 10.0  # +-10 V open circuit = +-5 V into a matched 50 ohm
OPEN_CIRCUIT_MIN_VPP = 0.02  # 20 mVpp open circuit = 10 mVpp into 50 ohm
HIGH_Z_REPLY_OHM = 9.9e37  # what the AFG answers for INFinity

# AFG3022C frequency range per shape, Hz (None: a shape without a frequency).
FREQUENCY_RANGE_HZ: dict[str, tuple[float, float] | None] = {
    "SIN": (1e-6, 25e6),
    "SQU": (1e-6, 12.5e6),
    "PULS": (1e-3, 12.5e6),
    "RAMP": (1e-6, 250e3),
    "SINC": (1e-6, 250e3),
    "GAUS": (1e-6, 250e3),
    "LOR": (1e-6, 250e3),
    "ERIS": (1e-6, 250e3),
    "EDEC": (1e-6, 250e3),
    "HAV": (1e-6, 250e3),
    "USER1": (1e-3, 12.5e6),
    "USER2": (1e-3, 12.5e6),
    "USER3": (1e-3, 12.5e6),
    "USER4": (1e-3, 12.5e6),
    "EMEM": (1e-3, 12.5e6),
    "EFIL": (1e-3, 12.5e6),
    "PRN": None,
    "DC": None,
}
# The shapes as the manual spells them; the query answers the short form.
SHAPE_WORDS = (
    "SINusoid",
    "SQUare",
    "PULSe",
    "RAMP",
    "PRNoise",
    "DC",
    "SINC",
    "GAUSsian",
    "LORentz",
    "ERISe",
    "EDECay",
    "HAVersine",
    "USER1",
    "USER2",
    "USER3",
    "USER4",
    "USER",
    "EMEMory",
    "EFILe",
)
# Vrms = Vpp / crest divisor, for the shapes with a closed form.
VRMS_DIVISOR = {"SIN": 2.0 * math.sqrt(2.0), "SQU": 2.0, "RAMP": 2.0 * math.sqrt(3.0)}
NO_BURST_SHAPES = ("DC", "PRN")
MIN_PULSE_WIDTH_S = 30e-9
MIN_TRANSITION_S = 18e-9
MAX_TRANSITION_FRACTION = 0.625  # of the pulse width
BURST_MAX_CYCLES = 1_000_000
TRIGGER_TIMER_RANGE_S = (1e-6, 500.0)
BURST_DELAY_MAX_S = 85.0


def load_factor(load_ohm: float) -> float:
    """Fraction of the open-circuit swing that appears across a load of `load_ohm`."""
    return 1.0 if math.isinf(load_ohm) else load_ohm / (load_ohm + SOURCE_OHM)


@dataclass
class ChannelState:
    """One channel's settings after *RST (the manual's default setup)."""

    load_ohm: float = 50.0
    output_on: bool = False
    inverted: bool = False
    shape: str = "SIN"
    frequency_hz: float = 1e6
    amplitude_vpp: float = 1.0
    offset_v: float = 0.0
    unit: str = "VPP"
    limit_high_v: float = 5.0
    limit_low_v: float = -5.0
    phase_rad: float = 0.0
    ramp_symmetry_pct: float = 100.0
    pulse_duty_pct: float = 50.0
    pulse_hold: str = "DUTY"
    pulse_delay_s: float = 0.0
    pulse_lead_s: float = MIN_TRANSITION_S
    pulse_trail_s: float = MIN_TRANSITION_S
    burst_on: bool = False
    burst_mode: str = "TRIG"
    burst_cycles: float = 5.0  # math.inf for INFinity
    burst_delay_s: float = 0.0
    extras: dict[str, bool] = field(default_factory=dict)  # modulation etc. states (all OFF)
    # Bench time at which the phase accumulator was at 0: set at *RST and at each change of
    # frequency or phase, kept through a change of shape, levels or duty (the AFG's DDS runs on).
    phase_origin_s: float = 0.0

    # ---- ranges --------------------------------------------------------------------
    def peak_v(self) -> float:
        """The largest |level| the load setting allows, V."""
        return OPEN_CIRCUIT_PEAK_V * load_factor(self.load_ohm)

    def amplitude_range_vpp(self) -> tuple[float, float]:
        """The programmable amplitude range at this load setting, Vpp."""
        factor = load_factor(self.load_ohm)
        return OPEN_CIRCUIT_MIN_VPP * factor, 2.0 * OPEN_CIRCUIT_PEAK_V * factor

    def frequency_range_hz(self, shape: str | None = None) -> tuple[float, float]:
        """The AFG3022C's frequency range for `shape` (default: the present shape), Hz."""
        span = FREQUENCY_RANGE_HZ.get(shape or self.shape)
        return span if span is not None else FREQUENCY_RANGE_HZ["SIN"]  # type: ignore[return-value]

    @property
    def swing_vpp(self) -> float:
        """The peak-to-peak swing the output really makes, Vpp (0 for DC)."""
        return 0.0 if self.shape == "DC" else self.amplitude_vpp

    def check_levels(self, amplitude_vpp: float, offset_v: float) -> None:
        """Raise -222 unless (amplitude, offset) fits the peak and the limits."""
        swing = 0.0 if self.shape == "DC" else amplitude_vpp
        high, low = offset_v + swing / 2.0, offset_v - swing / 2.0
        peak = self.peak_v()
        if not (-peak - 1e-12 <= low and high <= peak + 1e-12):
            raise ScpiError(-222, f"level {low:g}..{high:g} V outside +-{peak:g} V at this load setting")
        if not (self.limit_low_v - 1e-12 <= low and high <= self.limit_high_v + 1e-12):
            raise ScpiError(
                -222, f"level {low:g}..{high:g} V outside LIMit {self.limit_low_v:g}..{self.limit_high_v:g} V"
            )

    def fit_levels(self) -> None:
        """Shrink the amplitude, then move the offset, until the levels fit (after a change of
        load, limits or shape)."""
        top = min(self.peak_v(), self.limit_high_v)
        bottom = max(-self.peak_v(), self.limit_low_v)
        low_vpp, _ = self.amplitude_range_vpp()
        if self.shape != "DC":
            self.amplitude_vpp = max(min(self.amplitude_vpp, top - bottom), low_vpp)
            self.amplitude_vpp = min(self.amplitude_vpp, 2.0 * self.peak_v())
        half = self.swing_vpp / 2.0
        self.offset_v = min(max(self.offset_v, bottom + half), top - half)

    # ---- units ---------------------------------------------------------------------
    def unit_available(self, unit: str) -> bool:
        """VRMS needs a shape with a crest factor; DBM also a finite load (a power into it)."""
        if unit == "VPP":
            return True
        if self.shape not in VRMS_DIVISOR:
            return False
        return unit == "VRMS" or not math.isinf(self.load_ohm)

    def to_vpp(self, value: float, unit: str) -> float:
        """Convert an amplitude in `unit` (VPP, VRMS, DBM) to Vpp."""
        if not self.unit_available(unit):
            raise ScpiError(-221, f"amplitude unit {unit} is not available for {self.shape} at this load setting")
        if unit == "VPP":
            return value
        divisor = VRMS_DIVISOR[self.shape]
        vrms = value if unit == "VRMS" else math.sqrt(1e-3 * 10.0 ** (value / 10.0) * self.load_ohm)
        return vrms * divisor

    def from_vpp(self, vpp: float, unit: str) -> float:
        """Express an amplitude in Vpp in `unit`."""
        if unit == "VPP":
            return vpp
        vrms = vpp / VRMS_DIVISOR[self.shape]
        return vrms if unit == "VRMS" else 10.0 * math.log10(vrms * vrms / self.load_ohm / 1e-3)

    def keep_unit_usable(self) -> None:
        """A unit the shape or load cannot express reverts to VPP."""
        if not self.unit_available(self.unit):
            self.unit = "VPP"

    # ---- shape, frequency, pulse -----------------------------------------------------
    def set_shape(self, shape: str) -> None:
        """Change the shape; a frequency beyond the new shape's range is clamped into it."""
        self.shape = shape
        low, high = self.frequency_range_hz()
        self.frequency_hz = min(max(self.frequency_hz, low), high)
        if shape in NO_BURST_SHAPES:
            self.burst_on = False
        self.keep_unit_usable()
        self.fit_levels()

    @property
    def period_s(self) -> float:
        """1 / frequency, s."""
        return 1.0 / self.frequency_hz

    def pulse_width_s(self) -> float:
        """The pulse width, s (the duty cycle times the period)."""
        return self.pulse_duty_pct / 100.0 * self.period_s

    def set_frequency(self, frequency_hz: float) -> None:
        """Set the frequency; HOLD WIDTh keeps the pulse width (clamped), DUTY the duty cycle."""
        width_s = self.pulse_width_s()
        self.frequency_hz = frequency_hz
        if self.pulse_hold == "WIDT":
            width_s = min(max(width_s, MIN_PULSE_WIDTH_S), self.period_s - MIN_PULSE_WIDTH_S)
            self.pulse_duty_pct = 100.0 * width_s / self.period_s
        self.pulse_duty_pct = min(max(self.pulse_duty_pct, 0.001), 99.999)
        self.pulse_delay_s = min(self.pulse_delay_s, self.period_s)

    def width_range_s(self) -> tuple[float, float]:
        """The pulse widths this period allows, s."""
        return max(MIN_PULSE_WIDTH_S, 1e-5 * self.period_s), min(
            self.period_s - MIN_PULSE_WIDTH_S, 0.99999 * self.period_s
        )

    def transition_max_s(self) -> float:
        """The longest leading or trailing edge for this pulse width, s."""
        return MAX_TRANSITION_FRACTION * self.pulse_width_s()

    # ---- what the plant sees -----------------------------------------------------------
    def waveform(self, trigger_timer_s: float | None, trigger_s: float | None) -> Waveform | None:
        """The channel's output for the plant: None for DC (the offset is the level)."""
        if self.shape == "DC":
            return None
        burst = self.burst_on
        # A gated burst runs while the external gate is high; nothing drives it here, so it rests.
        cycles = self.burst_cycles if self.burst_mode == "TRIG" else 0.0
        return Waveform(
            shape=self.shape,
            frequency_hz=self.frequency_hz,
            amplitude_vpp=self.amplitude_vpp,
            offset_v=self.offset_v,
            phase_rad=self.phase_rad,
            duty=self.pulse_duty_pct / 100.0,
            symmetry=self.ramp_symmetry_pct / 100.0,
            inverted=self.inverted,
            burst_cycles=cycles if burst else None,
            burst_timer_s=trigger_timer_s if burst else None,
            burst_delay_s=self.burst_delay_s if burst else 0.0,
            trigger_s=trigger_s if burst else None,
            origin_s=None if burst else self.phase_origin_s,
        )
