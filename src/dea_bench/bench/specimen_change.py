"""The open bench of a run whose cases may need another pipe: the operator remounts it, or a
simulated bench (whose plant holds the specimen) is reopened with the new membrane."""

from __future__ import annotations

from dea_bench.bench.config import BenchConfig
from dea_bench.bench.open import Bench, open_bench
from dea_bench.core.clock import Clock
from dea_bench.model.membrane import Membrane


class BenchSession:
    """The open bench of a run on an inflated membrane, and how its specimen is changed between cases.

    A real bench stays open for the whole run: the operator remounts the pipe. A simulated
    bench's plant holds the specimen, so a remount closes it and opens a new one with the
    new membrane: `remount` then returns that bench, which the run goes on with.
    """

    def __init__(self, config: BenchConfig, clock: Clock, membrane: Membrane) -> None:
        self.config = config
        self.clock = clock
        self.bench: Bench = open_bench(config, clock, membrane)

    def remount(self, membrane: Membrane) -> Bench | None:
        """Mount another pipe (HV is off): ask the operator, or reopen a simulated bench and return it."""
        if not self.config.simulated:
            input(f"HV is off. Mount the pipe with a = {membrane.radius_m * 1e3:g} mm, then press Enter: ")
            return None
        old = self.bench
        failures = old.make_safe()
        old.close()
        if failures:
            raise RuntimeError(f"the simulated bench could not be made safe before reopening: {failures}")
        self.bench = open_bench(self.config, self.clock, membrane)
        return self.bench

    def close(self) -> None:
        """Close the bench now open."""
        self.bench.close()
