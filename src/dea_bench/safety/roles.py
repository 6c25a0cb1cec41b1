"""The seams between a run and its bench: what the guard and the step loops need of each role.

The HV output's role is `dea_bench.drivers.hv_output.HvOutput` (the HV seam, one page:
docs/hv-seam.md); the others are here.

`typing.Protocol` classes, so that the open `dea_bench.bench.open.Bench`, a simulated bench
and the tests' in-memory doubles all fit without inheriting from anything. The guard,
the step loops and the session are typed against these, not against `Any`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

from dea_bench.drivers.hv_output import HvOutput

if TYPE_CHECKING:
    from dea_bench.core.clock import Clock
    from dea_bench.safety.hv_off import HvOffResult


class PressureHeadRole(Protocol):
    """Sets a gauge pressure (Pa) and holds it; `check` raises if it no longer does."""

    def set_pressure_pa(self, pressure_pa: float, clock: Clock) -> float: ...
    def check(self) -> None: ...
    def make_safe(self) -> None: ...


class TransducerRole(Protocol):
    """Reads the gauge pressure at the membrane, Pa."""

    def read_pressure_pa(self) -> float: ...


class FrameRole(Protocol):
    """One camera frame: the image (uint8, gray or BGR) and its bench time, s."""

    @property
    def image(self) -> Any: ...
    @property
    def timestamp_s(self) -> float: ...


class CameraRole(Protocol):
    """Grabs frames of the side view."""

    def grab(self) -> FrameRole: ...
    def make_safe(self) -> None: ...


class InterlockRole(Protocol):
    """The relay in the amplifier's HV-enable loop: open = HV removed."""

    def arm(self) -> None: ...
    def open(self) -> None: ...
    def is_open(self) -> bool: ...
    def make_safe(self) -> None: ...


class BenchRole(Protocol):
    """An open bench as a run uses it (`dea_bench.bench.open.Bench` is one).

    `config` is the bench file's model (or None for a double); `transducer` and
    `interlock` are None when not fitted; `remove_hv` verifies the HV off and keeps the
    result as `last_hv_off`; `make_safe` returns what failed, never raises.
    """

    @property
    def config(self) -> Any: ...
    @property
    def amplifier(self) -> HvOutput: ...
    @property
    def pressure_head(self) -> PressureHeadRole: ...
    @property
    def camera(self) -> CameraRole: ...
    @property
    def last_hv_off(self) -> HvOffResult | None: ...

    def remove_hv(self) -> HvOffResult: ...
    def make_safe(self) -> Sequence[Exception]: ...


class LiveRole(Protocol):
    """A live display of a run (the terminal's, a plot window, a notebook's callback)."""

    def start(self, total_steps: int, duration_s: float, now_s: float, planned_ends_s: Any = None) -> None: ...
    def tick(self, now_s: float) -> None: ...
    def step(self, row: dict[str, Any], now_s: float) -> None: ...
    def event(self, kind: str, data: dict[str, Any], now_s: float) -> None: ...
    def stop(self, status: str, reason: str, detail: str) -> None: ...


if TYPE_CHECKING:  # the type checker proves that the open bench fits the role
    from dea_bench.bench.open import Bench

    _OPEN_BENCH_FITS: type[BenchRole] = Bench
