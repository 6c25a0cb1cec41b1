"""The simulated camera as an MJPEG stream on loopback, opened with OpenCV's VideoCapture."""

from __future__ import annotations

import urllib.request
from collections.abc import Iterator
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.simulators.bench import SimulatedBench, start_simulated_bench
from dea_bench.simulators.config import SimulationConfig
from dea_bench.vision import measure_frame

PRESSURE_PA = 1370.0
CONFIG = SimpleNamespace(
    camera=SimpleNamespace(width=640, height=480),
    simulation=SimulationConfig(camera={"metres_per_pixel": 60e-6}),
)


@pytest.fixture()
def sim() -> Iterator[SimulatedBench]:
    bench = start_simulated_bench(CONFIG, VirtualClock(), camera_stream=True, camera_fps=20.0)
    yield bench
    bench.stop()


def pressurise(sim: SimulatedBench) -> None:
    plant, s = sim.plant, sim.plant.settings
    plant.stage_home()
    plant.clock.sleep(s.sim.stage_travel_steps / plant.stage_speed_steps_per_s)
    steps = s.head_zero_steps + round(PRESSURE_PA / (s.water_density_kg_m3 * s.gravity_m_s2 * s.metres_per_step))
    assert plant.stage_move_abs(steps)
    plant.clock.sleep(steps / plant.stage_speed_steps_per_s + 1.0)


def test_videocapture_opens_the_stream_and_sees_the_dome(sim: SimulatedBench) -> None:
    pressurise(sim)
    capture = cv2.VideoCapture(sim.addresses["camera"], cv2.CAP_FFMPEG)
    try:
        assert capture.isOpened(), f"OpenCV cannot open {sim.addresses['camera']}"
        ok, image = capture.read()
        assert ok and image.shape == (480, 640, 3)  # JPEG frames decode as BGR
    finally:
        capture.release()
    measured = measure_frame(
        cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), pipe_radius_m=sim.plant.settings.membrane.radius_m
    )
    assert measured.quality == "ok"
    assert measured.apex_deflection_m == pytest.approx(sim.plant.apex_m, abs=3 * 60e-6)


def test_a_snapshot_is_one_jpeg_and_other_paths_are_404(sim: SimulatedBench) -> None:
    base = sim.addresses["camera"].rsplit("/", 1)[0]
    with urllib.request.urlopen(f"{base}/frame.jpg", timeout=5) as response:
        assert response.headers["Content-Type"] == "image/jpeg"
        image = cv2.imdecode(np.frombuffer(response.read(), np.uint8), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (480, 640)
    with pytest.raises(urllib.error.HTTPError) as info:
        urllib.request.urlopen(f"{base}/nothing", timeout=5)
    assert info.value.code == 404


def test_camera_loss_ends_the_stream() -> None:
    config = SimpleNamespace(
        camera=CONFIG.camera,
        simulation=SimulationConfig(faults=[{"kind": "camera_loss", "after_s": 1.0}]),
    )
    with start_simulated_bench(config, VirtualClock(), camera_stream=True) as sim:
        sim.plant.clock.sleep(2.0)
        capture = cv2.VideoCapture(sim.addresses["camera"], cv2.CAP_FFMPEG)
        try:
            ok = capture.isOpened() and capture.read()[0]
        finally:
            capture.release()
        assert not ok
