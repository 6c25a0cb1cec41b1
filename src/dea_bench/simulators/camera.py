"""The simulated side-view camera: frames of the plant's current dome profile.

Each grab renders the true profile (with the configured apex noise) through
`dea_bench.simulators.scene.render_side_view`, with the pipe's inner radius as the scale
reference, and stamps it with the bench clock. Faults: camera_loss ends the frames.
"""

from __future__ import annotations

import logging

import numpy as np

from dea_bench.clock import Clock
from dea_bench.drivers.camera import Frame
from dea_bench.errors import InstrumentError
from dea_bench.simulators.config import CameraSceneConfig
from dea_bench.simulators.plant import Plant
from dea_bench.simulators.scene import render_side_view, textured_background

log = logging.getLogger(__name__)


class SimulatedCamera:
    """A camera (the drivers' Camera protocol) looking at the plant's membrane from the side."""

    def __init__(
        self,
        plant: Plant,
        clock: Clock,
        *,
        width_px: int = 1280,
        height_px: int = 960,
        scene: CameraSceneConfig | None = None,
    ) -> None:
        self._plant = plant
        self._clock = clock
        self.size_px = (int(width_px), int(height_px))
        self.scene = scene or plant.settings.sim.camera
        self._index = 0
        self._closed = False
        self._backdrop = self._make_backdrop()

    @property
    def metres_per_pixel(self) -> float:
        """Return the true image scale, m/px."""
        return self.scene.metres_per_pixel

    @property
    def pipe_radius_m(self) -> float:
        """Return the pipe's inner radius (the clamp radius), m: the scale reference."""
        return self._plant.settings.membrane.radius_m

    def grab(self) -> Frame:
        """Render and return the next frame; InstrumentError when closed or lost."""
        if self._closed:
            raise InstrumentError("simulated camera: grab() after close()")
        if self.scene.frame_interval_s > 0:
            self._clock.sleep(self.scene.frame_interval_s)
        plant = self._plant
        plant.update()
        plant.count_command("camera")
        if plant.faults.camera_lost:
            raise InstrumentError("simulated camera: no frame (the camera stopped delivering)")
        radius_m, deflection_m = self._profile_with_noise()
        with plant.lock:
            rng = np.random.default_rng(plant.rng.integers(0, 2**63 - 1))
        image = render_side_view(
            radius_m,
            deflection_m,
            pipe_radius_m=self.pipe_radius_m,
            metres_per_pixel=self.metres_per_pixel,
            size_px=self.size_px,
            tilt_rad=self.scene.tilt_rad,
            noise_std=self.scene.noise_std,
            blur_px=self.scene.blur_px,
            lighting=self.scene.lighting,
            background=self._backdrop if self._backdrop is not None else self.scene.background_grey,
            highlight=self.scene.highlight_grey,
            pipe=self.scene.pipe,
            cut_line=self.scene.cut_line,
            cut_line_px=self.scene.cut_line_px,
            jpeg_quality=self.scene.jpeg_quality,
            rng=rng,
        )
        frame = Frame(image=image, timestamp_s=self._clock.now(), index=self._index)
        self._index += 1
        return frame

    def _make_backdrop(self) -> np.ndarray | None:
        """A textured backdrop, drawn once from the plant's seed (None: a plain grey)."""
        if self.scene.texture_grey <= 0.0:
            return None
        with self._plant.lock:
            rng = np.random.default_rng(self._plant.rng.integers(0, 2**63 - 1))
        return textured_background(
            self.size_px, self.scene.background_grey, self.scene.texture_grey, self.scene.texture_px, rng
        )

    def _profile_with_noise(self) -> tuple[np.ndarray, np.ndarray]:
        plant = self._plant
        profile = plant.profile()
        if profile is None:  # the membrane is gone: a bare rim
            radius_m = np.linspace(0.0, self.pipe_radius_m, 8)
            return radius_m, np.zeros_like(radius_m)
        radius_m, deflection_m = profile
        apex_m = float(np.max(deflection_m))
        if apex_m > 0:
            noisy_apex_m = max(apex_m + plant.gauss(plant.settings.sim.apex_noise_m), 0.0)
            deflection_m = deflection_m * (noisy_apex_m / apex_m)
        return radius_m, deflection_m

    def make_safe(self) -> None:
        """Nothing to make safe: a camera only looks."""

    def close(self) -> None:
        """Stop delivering frames; idempotent."""
        self._closed = True
