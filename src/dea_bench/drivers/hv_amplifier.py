"""An analog-programmed HV amplifier (Matsusada HOPP-5P(A)) driven by a generator channel.

Output = gain x input. The generator's level is the amplifier's input, its output
state is the amplifier's enable, and the optional monitor outputs (V per kV, V per uA)
are read through a SCPI meter. Gain and monitor scales are not published for this
amplifier: they come from the bench file, calibrated against an HV probe.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from dea_bench.core.errors import InstrumentError, LimitError
from dea_bench.drivers.function_generator import AFG3000, WaveformSetup
from dea_bench.drivers.hv_output import Wave
from dea_bench.drivers.interlock import RelayInterlock
from dea_bench.drivers.meter import ScpiMeter

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Monitor:
    """One analog monitor output: the meter channel and volts at the meter per unit.

    `volts_per_unit` is V per kV for the voltage monitor and V per uA for the current one.
    """

    channel: int
    volts_per_unit: float


def voltage_from_monitor_v(monitor: Monitor, meter_v: float) -> float:
    """The HV output (V) that the voltage monitor's reading `meter_v` (V at the meter) means."""
    return meter_v / monitor.volts_per_unit * 1e3  # V per kV -> V


def current_from_monitor_a(monitor: Monitor, meter_v: float) -> float:
    """The HV output current (A) that the current monitor's reading `meter_v` means."""
    return meter_v / monitor.volts_per_unit * 1e-6  # V per uA -> A


def read_monitors(
    meter: ScpiMeter, voltage: Monitor | None, current: Monitor | None
) -> tuple[float | None, float | None]:
    """Read both monitors in one scan of `meter` (`read_voltages_v`); (V, A), None for a
    monitor that is not fitted (and no query when neither is)."""
    channels = [m.channel for m in (voltage, current) if m is not None]
    if not channels:
        return None, None
    values = dict(zip(channels, meter.read_voltages_v(channels)))
    return (
        None if voltage is None else voltage_from_monitor_v(voltage, values[voltage.channel]),
        None if current is None else current_from_monitor_a(current, values[current.channel]),
    )


@dataclass(frozen=True)
class AmplifierSettings:
    """The amplifier's calibration and limits, in SI units (V, V/V, V/s, A)."""

    gain_v_per_v: float
    max_output_v: float
    slew_rate_v_per_s: float
    current_limit_a: float
    voltage_monitor: Monitor | None = None
    current_monitor: Monitor | None = None
    # HV off counts as verified once the voltage monitor reads at most this, within the time.
    hv_off_threshold_v: float = 30.0
    hv_off_timeout_s: float = 2.0

    def __post_init__(self) -> None:
        for name in (
            "gain_v_per_v",
            "max_output_v",
            "slew_rate_v_per_s",
            "current_limit_a",
            "hv_off_threshold_v",
            "hv_off_timeout_s",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise LimitError(f"amplifier {name} must be a positive finite number, got {value!r}")
        for monitor in (self.voltage_monitor, self.current_monitor):
            if monitor is not None and not (monitor.volts_per_unit > 0 and math.isfinite(monitor.volts_per_unit)):
                raise LimitError(f"amplifier monitor scale {monitor.volts_per_unit!r} must be positive")

    @property
    def generator_limit_v(self) -> float:
        """The generator level that gives max_output_v: the hardware clamp, V."""
        return self.max_output_v / self.gain_v_per_v


class HVAmplifier:
    """The HV output, in volts at the HV terminal (0 to max_output_v): an `HvOutput`
    (`dea_bench.drivers.hv_output`) whose own off path is the generator's output."""

    off_path = "generator"

    def __init__(
        self,
        generator: AFG3000,
        settings: AmplifierSettings,
        meter: ScpiMeter | None = None,
        interlock: RelayInterlock | None = None,
    ) -> None:
        self.generator = generator
        self.settings = settings
        self.meter = meter
        self.interlock = interlock
        self.setpoint_v: float | None = None
        self.enabled = False

    def configure(self) -> None:
        """Configure the generator: DC into high-Z, hardware limit max_output_v / gain, output off."""
        self.enabled = False
        self.generator.configure_dc(self.settings.generator_limit_v)
        self.setpoint_v = 0.0

    def set_voltage_v(self, voltage_v: float) -> None:
        """Set the HV output in V (float, 0 to max_output_v); refused before anything is sent."""
        max_v = self.settings.max_output_v
        if not (0.0 <= voltage_v <= max_v):
            raise LimitError(f"HV setpoint {voltage_v!r} V is outside [0, {max_v}] V; nothing sent")
        # Division rounds monotonically, so voltage_v <= max_v keeps the level <= the clamp.
        self.generator.set_level_v(voltage_v / self.settings.gain_v_per_v)
        self.setpoint_v = voltage_v

    def set_waveform(self, wave: Wave) -> None:
        """Program `wave` (V at the HV terminal) through 0 V: the generator's output goes off
        first and stays off (enable it after). LimitError, nothing sent, outside [0, max_output_v]."""
        max_v = self.settings.max_output_v
        if not (0.0 <= wave.low_v < wave.high_v <= max_v):
            raise LimitError(
                f"HV wave {wave.low_v!r}..{wave.high_v!r} V is outside [0, {max_v}] V (or not rising); nothing sent"
            )
        gain = self.settings.gain_v_per_v
        setup = WaveformSetup(
            shape=wave.shape,
            frequency_hz=wave.frequency_hz,
            low_v=wave.low_v / gain,
            high_v=wave.high_v / gain,
            duty_pct=wave.duty * 100.0,
            symmetry_pct=wave.symmetry * 100.0,
            burst_cycles=wave.cycles,
        )
        self.enabled = False  # the switch goes through output off
        self.generator.configure_waveform(setup)
        self.setpoint_v = wave.high_v

    def trigger(self) -> None:
        """Start one burst of the programmed wave."""
        self.generator.trigger_burst()

    def verify_configuration(self) -> None:
        """Read back the generator's whole configuration; InstrumentError (output off) on a difference."""
        self.generator.verify_configuration()

    def configuration_lost(self) -> list[str]:
        """The generator's settings a reset would undo that no longer hold (empty: none)."""
        return self.generator.reset_signs()

    def enable(self) -> None:
        """Switch the HV on at the present setpoint: close the interlock (if fitted), then output on."""
        if self.interlock is not None:
            self.interlock.arm()
        self.generator.set_output(True)
        self.enabled = True

    def disable(self) -> None:
        """Switch the HV off: the generator's output off, then open the interlock (if fitted)."""
        self.enabled = False  # believe off even if the check after it fails
        self.generator.set_output(False)
        if self.interlock is not None:
            self.interlock.open()

    def output_reads_off(self) -> bool:
        """Read the generator's output state back: True when it reports the output off."""
        return not self.generator.output_enabled()

    def ramp_time_s(self, from_v: float, to_v: float) -> float:
        """Time the amplifier needs to slew from `from_v` to `to_v`, in s."""
        return abs(to_v - from_v) / self.settings.slew_rate_v_per_s

    def measured_voltage_v(self) -> float | None:
        """Read the HV output from the voltage monitor in V (None without a monitor)."""
        monitor = self.settings.voltage_monitor
        if monitor is None or self.meter is None:
            return None
        return voltage_from_monitor_v(monitor, self.meter.read_voltage_v(monitor.channel))

    def measured_current_a(self) -> float | None:
        """Read the HV output current from the current monitor in A (None without a monitor)."""
        monitor = self.settings.current_monitor
        if monitor is None or self.meter is None:
            return None
        return current_from_monitor_a(monitor, self.meter.read_voltage_v(monitor.channel))

    def measured_monitors(self) -> tuple[float | None, float | None]:
        """Read (voltage monitor V, current A) in one scan of the meter, so a poll costs one
        round trip; None for a monitor the bench does not have."""
        if self.meter is None:
            return None, None
        return read_monitors(self.meter, self.settings.voltage_monitor, self.settings.current_monitor)

    def make_safe(self) -> None:
        """Output off FIRST, then input level 0; each step attempted even if the other raised.

        Idempotent. Raises InstrumentError listing the failed steps.
        """
        failures: list[Exception] = []
        try:
            self.generator.output_off()
            self.enabled = False
        except Exception as exc:  # still zero the level: it is the second barrier
            log.error("HV amplifier: output off failed: %s", exc)
            failures.append(exc)
        try:
            self.generator.zero_level()
            self.setpoint_v = 0.0
        except Exception as exc:
            log.error("HV amplifier: zero level failed: %s", exc)
            failures.append(exc)
        if failures:
            raise InstrumentError(
                "HV amplifier: make_safe incomplete: " + "; ".join(str(exc) for exc in failures)
            ) from failures[0]
