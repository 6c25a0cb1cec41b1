"""Write the hard vision frames of tests/data/vision/ and their truth (vision-frames.json).

Run from the repository: `python tests/data/make_vision_frames.py`. The frames are drawn
by dea_bench.benchmarks.scenegen (independent of the simulated camera) and saved as a
consumer camera would save them (JPEG), so the committed files are what the tests read;
this script is only how they were made.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from dea_bench.benchmarks.scenegen import COMBINED, Stage, random_view

HERE = Path(__file__).parent / "vision"

FRAMES = {
    "combined-1280x960.jpg": ((1280, 960), {**COMBINED, "jpeg_quality": None}, 80),
    "dark-line-texture-1920x1080.jpg": (
        (1920, 1080),
        {"cut_line": "dark", "backdrop": "texture", "texture_grey": 12.0, "vignetting": 0.3, "color": True},
        80,
    ),
    "paper-neo-hookean-tilted-1280x960.jpg": (
        (1280, 960),
        {"backdrop": "paper", "shape": "neo-hookean", "tilt_rad": -0.025, "highlight": 0.03, "objects": True},
        75,
    ),
    "wall-side-light-margin-1280x960.jpg": (
        (1280, 960),
        {"backdrop": "wall", "side_light": 0.5, "margin_m": 0.5e-3, "cut_line": "bright", "highlight": 0.05},
        85,
    ),
    "clipped-top-960x720.jpg": ((960, 720), {**COMBINED, "jpeg_quality": None, "rim_row": 0.1, "span": 0.6}, 85),
    "flat-membrane-960x720.jpg": ((960, 720), {**COMBINED, "jpeg_quality": None, "dome": False}, 85),
    "dark-960x720.jpg": ((960, 720), {**COMBINED, "jpeg_quality": None, "exposure": 0.03}, 85),
}


def main() -> None:
    HERE.mkdir(exist_ok=True)
    truths = {}
    for index, (name, (size, changes, quality)) in enumerate(FRAMES.items()):
        rng = np.random.default_rng(1000 + index)
        view = random_view(rng, size, **changes)
        image, truth = Stage(view, rng).frame(rng)
        cv2.imwrite(str(HERE / name), image, [cv2.IMWRITE_JPEG_QUALITY, quality])
        truths[name] = {**truth.to_json(), "jpeg_quality": quality}
    (HERE / "vision-frames.json").write_text(json.dumps(truths, indent=1) + "\n")


if __name__ == "__main__":
    main()
