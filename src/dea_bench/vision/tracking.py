"""A run's vision: each step's frames measured with the bench's hints, tracked from the last
step's, and the dome's footprint watched from step to step (the scale rests on it)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from dea_bench.vision import measure_frames

# A footprint further than this many standard errors of the difference from the pipe's last
# one is a new view: a camera knocked or refocused, or a rim found elsewhere. Both errors
# carry the 0.4 px floor for the clamp's kink and the extrapolation's model, taken here as
# independent (the dome's shape changes between two steps): the generous side. Beyond 4 sigma
# a normal difference falls 6 times in 100,000: once in some 500 Fig. 7 sweeps of 31 steps.
FOOTPRINT_SIGMAS = 4.0


@dataclass(frozen=True)
class FootprintChange:
    """The dome's footprint (px) moved beyond its uncertainty between two measurements of one
    pipe (radius pipe_radius_m, m): `before_px` +- `before_std_px`, now `now_px` +- `now_std_px`."""

    before_px: float
    before_std_px: float
    now_px: float
    now_std_px: float
    pipe_radius_m: float

    @property
    def sigmas(self) -> float:
        """The change in standard errors of the difference."""
        return (self.now_px - self.before_px) / math.hypot(self.before_std_px, self.now_std_px)

    def detail(self) -> str:
        """The change in words, with the scale each footprint gives."""
        diameter_m = 2.0 * self.pipe_radius_m
        return (
            f"the dome's footprint is {self.now_px:.1f} ± {self.now_std_px:.1f} px, "
            f"{self.before_px:.1f} ± {self.before_std_px:.1f} px before ({self.sigmas:+.1f} sigma; "
            f"{diameter_m / self.before_px * 1e6:.4g} -> {diameter_m / self.now_px * 1e6:.4g} um/px "
            f"from the {self.pipe_radius_m * 1e3:g} mm pipe): the camera moved or was refocused, or the rim is "
            "found elsewhere; the apexes before and after are on different scales"
        )

    def to_json(self) -> dict[str, float]:
        """The fields of a `footprint_changed` event (px, m)."""
        return {
            "footprint_px": self.now_px,
            "footprint_std_px": self.now_std_px,
            "footprint_before_px": self.before_px,
            "footprint_before_std_px": self.before_std_px,
            "sigmas": self.sigmas,
            "metres_per_pixel": 2.0 * self.pipe_radius_m / self.now_px,
            "metres_per_pixel_before": 2.0 * self.pipe_radius_m / self.before_px,
        }


class TrackingVision:
    """The run's default vision: `measure_frames` with the bench's [camera] hints, each step's
    frames tracked from the last step's (one case, one pipe: a new radius starts afresh).

    Tracking reuses the dome's region found before instead of searching the whole frame
    again (~20 ms against ~1 ms a frame); a frame whose dome is not where the track says
    is measured from scratch (`dea_bench.vision.track`), so a rupture is still seen.
    pipe_radius_tolerance: the protocol's `[specimen] radius_tolerance` (relative, +-), which
    the scale from the footprint carries.

    The footprint, whose width is the scale (2 x the pipe radius), is watched: a tracked frame
    carries the footprint of the frame it was tracked from, and gives the track up when the
    dome's foot or the pipe's walls moved (vision/track.py), so a view that moved or zoomed is
    measured from scratch, footprint and all. Each measurement's footprint is compared with the
    pipe's last: one that moved beyond FOOTPRINT_SIGMAS is a `FootprintChange` for
    `take_footprint_change`, and the one compared from then on.
    """

    def __init__(self, hints: Any, pipe_radius_tolerance: float = 0.0) -> None:
        self.hints = hints
        self.pipe_radius_tolerance = pipe_radius_tolerance  # relative, +-: the scale's uncertainty
        self._last: Any = None
        self._radius_m: float | None = None
        self._footprint: tuple[float, float] | None = None  # the pipe's last footprint, px: (width, std)
        self._change: FootprintChange | None = None

    def __call__(self, images: list[Any], *, pipe_radius_m: float) -> Any:
        if pipe_radius_m != self._radius_m:
            self._last, self._radius_m, self._footprint = None, pipe_radius_m, None
        result = measure_frames(
            images,
            pipe_radius_m=pipe_radius_m,
            hints=self.hints,
            previous=self._last,
            pipe_radius_tolerance=self.pipe_radius_tolerance,
        )
        change = self._compare(_footprint(result), pipe_radius_m)
        if change is not None:
            self._change = change
        self._last = result if result.track is not None else None
        return result

    def take_footprint_change(self) -> FootprintChange | None:
        """Return the footprint change seen since the last call (None: none), and forget it."""
        change, self._change = self._change, None
        return change

    def _compare(self, footprint: tuple[float, float] | None, pipe_radius_m: float) -> FootprintChange | None:
        """Compare `footprint` (px: width, std) with the pipe's last; keep it as the last."""
        if footprint is None:
            return None
        before, self._footprint = self._footprint, footprint
        if before is None or footprint == before:
            return None
        change = FootprintChange(before[0], before[1], footprint[0], footprint[1], pipe_radius_m)
        if abs(change.sigmas) > FOOTPRINT_SIGMAS:
            return change
        self._footprint = before  # within its uncertainty: still the same view
        return None


def _footprint(result: Any) -> tuple[float, float] | None:
    """The (width, standard error) px of an "ok" measurement's footprint, or None."""
    width = getattr(result, "footprint_px", None)
    std = getattr(result, "footprint_std_px", None)
    if getattr(result, "quality", None) != "ok" or width is None or std is None:
        return None
    if not (math.isfinite(width) and math.isfinite(std) and std > 0.0):
        return None
    return float(width), float(std)
