"""Vision: frame in, measurement out (dome, rim, scale, apex, quality); no knowledge of drivers."""

from dea_bench.vision.hints import ViewHints
from dea_bench.vision.measure import (
    NO_DOME_PX,
    QUALITIES,
    ApexBudget,
    Geometry,
    ProfileMeasurement,
    Reference,
    Track,
    calibrate_reference,
    combine,
    measure_frame,
    measure_frames,
)

__all__ = [
    "NO_DOME_PX",
    "QUALITIES",
    "ApexBudget",
    "Geometry",
    "ProfileMeasurement",
    "Reference",
    "Track",
    "ViewHints",
    "calibrate_reference",
    "combine",
    "measure_frame",
    "measure_frames",
]
