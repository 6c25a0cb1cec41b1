"""The overlay: what the measurement found, drawn on the frame; kept by a run, shown by the report."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from dea_bench.benchmarks.scenegen import COMBINED, Stage, random_view
from dea_bench.cli import main
from dea_bench.vision import measure_frame
from dea_bench.vision.overlay import draw_overlay

RUN = """
name = "overlay"
pressure = "1.37kPa"
frames_per_step = 1
frames = "all"
frames_overlay = true
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0kV", "1kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "500V"
[settling]
settle = "0.5s"
"""

BENCH = """
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
[transducer]
[camera]
width = 640
height = 480
[simulation]
[simulation.camera]
metres_per_pixel = "100um"
pipe = "transparent"
cut_line = "dark"
texture_grey = 8.0
"""


def _frame():
    rng = np.random.default_rng(2)
    view = random_view(rng, (1280, 960), **COMBINED)
    image, truth = Stage(view, rng).frame(rng)
    return image, truth, view


def test_the_overlay_draws_rim_apex_and_footprint_where_they_were_found() -> None:
    image, truth, view = _frame()
    m = measure_frame(image, pipe_radius_m=view.pipe_radius_m)
    drawn = draw_overlay(image, m)
    assert drawn.shape == image.shape and drawn.dtype == np.uint8
    changed = np.any(drawn != image, axis=2)
    # The apex marker and the rim line are drawn where the truth has them.
    x, y = int(truth.apex_x_px), int(truth.apex_y_px)
    assert changed[y - 3 : y + 4, x - 3 : x + 4].any()
    rim_y = int(round(truth.rim_row_px))
    assert changed[rim_y - 2 : rim_y + 3, 630:650].any()
    assert not changed[850:, :200].any()  # far from everything, the frame is untouched


def test_a_flagged_frame_gets_its_reason_written_on_it() -> None:
    black = np.zeros((480, 640), np.uint8)
    m = measure_frame(black, pipe_radius_m=16e-3)
    drawn = draw_overlay(black, m)
    assert m.quality == "dark" and drawn.ndim == 3
    assert np.count_nonzero(drawn[:120]) > 500  # the caption, top left
    assert np.count_nonzero(drawn[240:]) == 0


def test_a_run_keeps_overlays_and_the_report_shows_the_first_and_last(tmp_path: Path, capsys) -> None:
    (tmp_path / "run.toml").write_text(RUN)
    (tmp_path / "bench.toml").write_text(BENCH)
    out = tmp_path / "out"
    argv = ["run", str(tmp_path / "run.toml"), "--bench", str(tmp_path / "bench.toml"), "--out", str(out)]
    assert main(argv) == 0
    frames = sorted(p.name for p in (out / "frames").iterdir())
    assert "step-0000.png" in frames and "step-0000-overlay.png" in frames
    steps = (out / "steps.csv").read_text()
    assert "step-0000-overlay" not in steps  # the record's frame column stays the frame
    assert main(["report", str(out)]) == 0
    for name in ("overlay_first.png", "overlay_last.png"):
        drawn = cv2.imread(str(out / name))
        assert drawn is not None and drawn.shape == (480, 640, 3)
    assert json.loads((out / "run.json").read_text())["status"] == "completed"
