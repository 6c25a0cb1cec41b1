"""A simulated Alicat-style pressure gauge: poll `A` + CR, reply `A +1.3700 kPa` + CR.

The reply is space-separated: the unit id, the gauge pressure in the configured unit
(true pressure at the membrane plus noise), then the unit label, which clients ignore.
Lines for another unit id get no reply (a shared RS-485 line); an unknown request for
this unit gets `A ?`.
"""

from __future__ import annotations

from dea_bench.core.units import TRANSDUCER_UNITS_PA
from dea_bench.simulators.plant import Plant

# The same table as the driver's and the bench file's (a unit one accepts, all accept).
PA_PER_UNIT = TRANSDUCER_UNITS_PA


class SimulatedPressureTransducer:
    """The gauge on the pressure line, reading the plant's true pressure."""

    def __init__(self, plant: Plant, *, unit: str = "kPa", unit_id: str = "A") -> None:
        if unit not in PA_PER_UNIT:
            raise ValueError(f"transducer unit {unit!r} is not one of {', '.join(PA_PER_UNIT)}")
        self._plant = plant
        self.unit = unit
        self.unit_id = unit_id.upper()

    def reading_pa(self) -> float:
        """Return one reading, Pa: the true pressure plus the configured noise."""
        plant = self._plant
        return plant.pressure_pa + plant.gauss(plant.settings.sim.pressure_noise_pa)

    def handle_line(self, line: str) -> str | None:
        """Handle one request line; return the reply (no terminator) or None."""
        text = line.strip().upper()
        if not text.startswith(self.unit_id):
            return None
        if text != self.unit_id:
            return f"{self.unit_id} ?"
        value = self.reading_pa() / PA_PER_UNIT[self.unit]
        # Five significant digits in every unit (a fixed 4 decimals would read 1.37 kPa as 0.0014 MPa).
        return f"{self.unit_id} {value:+#.5g} {self.unit}"
