"""A run's vision: each step's frames measured with the bench's hints, tracked from the last step's."""

from __future__ import annotations

from typing import Any

from dea_bench.vision import measure_frames


class TrackingVision:
    """The run's default vision: `measure_frames` with the bench's [camera] hints, each step's
    frames tracked from the last step's (one case, one pipe: a new radius starts afresh).

    Tracking reuses the dome's region found before instead of searching the whole frame
    again (~20 ms against ~1 ms a frame); a frame whose dome is not where the track says
    is measured from scratch (`dea_bench.vision.track`), so a rupture is still seen.
    pipe_radius_tolerance: the protocol's `[specimen] radius_tolerance` (relative, +-), which
    the scale from the footprint carries.
    """

    def __init__(self, hints: Any, pipe_radius_tolerance: float = 0.0) -> None:
        self.hints = hints
        self.pipe_radius_tolerance = pipe_radius_tolerance  # relative, +-: the scale's uncertainty
        self._last: Any = None
        self._radius_m: float | None = None

    def __call__(self, images: list[Any], *, pipe_radius_m: float) -> Any:
        if pipe_radius_m != self._radius_m:
            self._last, self._radius_m = None, pipe_radius_m
        result = measure_frames(
            images,
            pipe_radius_m=pipe_radius_m,
            hints=self.hints,
            previous=self._last,
            pipe_radius_tolerance=self.pipe_radius_tolerance,
        )
        self._last = result if result.track is not None else None
        return result
