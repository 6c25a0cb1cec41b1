"""The simulated side-view camera: frames of the plant's current dome profile.

Each grab shows the true profile through `dea_bench.simulators.scene`, with the pipe's
inner radius as the scale reference, stamped with the bench clock. The scene before the
sensor (`render_clean`: the dome with its apex noise, the pipe, the light, the blur) is
drawn once per true state of the membrane and kept; every frame then gets its own
sensor noise (a window of one noise field drawn once: `NoiseBank`) and compression
(`expose`). So the frames of one step share one apex noise draw (the dome's scatter
from step to step) and differ by their sensor noise, and a five-frame step costs one
rendering. A lens (`dea_bench.core.lens`: [simulation.camera]'s, else the bench's
[camera]'s) distorts the scene as the real camera's would: the scene is drawn whole and
resampled through the lens (`LensWarp`). Faults: camera_loss ends the frames; camera_bump
zooms the view about the rim's centre and shifts it (the scene is then drawn anew).
"""

from __future__ import annotations

import logging

import cv2
import numpy as np

from dea_bench.core.bench_defaults import CAMERA_HEIGHT_PX, CAMERA_WIDTH_PX
from dea_bench.core.clock import Clock
from dea_bench.core.errors import InstrumentError
from dea_bench.core.lens import Lens
from dea_bench.drivers.camera import Frame
from dea_bench.simulators.config import CameraSceneConfig
from dea_bench.simulators.plant import Plant
from dea_bench.simulators.scene import (
    RIM_ROW_SHARE,
    NoiseBank,
    blur_margin_px,
    cut_line_grey,
    dome_rows,
    expose,
    render_clean,
    textured_background,
)

log = logging.getLogger(__name__)


class LensWarp:
    """Draw a scene through a lens: each pixel of the camera's frame shows the scene where the
    lens takes it from (`Lens.undistort` of the pixel; maps made once, bilinear)."""

    def __init__(self, lens: Lens, width_px: int, height_px: int) -> None:
        self.lens = lens
        v, u = np.mgrid[0:height_px, 0:width_px].astype(np.float64)
        ideal_u, ideal_v = lens.undistort(u.ravel(), v.ravel())
        self.map_xy, self.map_fraction = cv2.convertMaps(
            ideal_u.reshape(u.shape).astype(np.float32), ideal_v.reshape(v.shape).astype(np.float32), cv2.CV_16SC2
        )

    def __call__(self, scene: np.ndarray) -> np.ndarray:
        """The camera's frame of an ideal (undistorted) scene of the same size."""
        return np.asarray(
            cv2.remap(scene, self.map_xy, self.map_fraction, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        )


class SimulatedCamera:
    """A camera (the drivers' Camera protocol) looking at the plant's membrane from the side,
    through `lens` when given (None: an ideal lens)."""

    def __init__(
        self,
        plant: Plant,
        clock: Clock,
        *,
        width_px: int = CAMERA_WIDTH_PX,
        height_px: int = CAMERA_HEIGHT_PX,
        scene: CameraSceneConfig | None = None,
        lens: Lens | None = None,
    ) -> None:
        self._plant = plant
        self._clock = clock
        self.size_px = (int(width_px), int(height_px))
        self.scene = scene or plant.settings.sim.camera
        self._index = 0
        self._closed = False
        self._backdrop = self._make_backdrop()
        backdrop = self._backdrop if self._backdrop is not None else self.scene.background_grey
        self._cut_line_level = cut_line_grey(self.scene.cut_line, backdrop)  # once: a median of the frame
        self._clean: np.ndarray | None = None  # the last state's scene before the sensor
        self._clean_key: tuple[float, ...] | None = None
        self._clean_apex_px: float | None = None  # the apex (px) the scene above was drawn with
        self._work: np.ndarray | None = None  # scratch for each frame's noise
        self._noise: NoiseBank | None = None  # every frame's sensor noise, drawn once
        self.lens = lens if lens is not None and not lens.identity else None
        self._view = (1.0, 0.0)  # (zoom, shift px): the camera_bump faults' view
        self._warp = LensWarp(self.lens, *self.size_px) if self.lens is not None else None

    @property
    def metres_per_pixel(self) -> float:
        """Return the true image scale, m/px (a camera_bump's zoom included)."""
        return self.scene.metres_per_pixel / self._view[0]

    @property
    def rim_row_px(self) -> float | None:
        """Return the rim's row where a camera_bump moved it, px (None: the scene's default)."""
        shift_px = self._view[1]
        return None if shift_px == 0.0 else RIM_ROW_SHARE * self.size_px[1] + shift_px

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
        view = plant.faults.camera_view
        if view != self._view:  # bumped: every row of the scene moves
            self._view, self._clean, self._clean_key = view, None, None
        with plant.lock:
            rng = np.random.default_rng(plant.rng.integers(0, 2**63 - 1))
        clean = self._clean_scene(plant.profile(), rng)
        if self._work is None or self._work.shape != clean.shape:
            self._work = np.empty(clean.shape, np.float32)
        if self._noise is None or self._noise.shape != clean.shape:
            self._noise = NoiseBank(clean.shape, rng, std=self.scene.noise_std)
        image = expose(
            clean,
            noise_std=self.scene.noise_std,
            jpeg_quality=self.scene.jpeg_quality,
            rng=rng,
            work=self._work,
            noise=self._noise,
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

    def _clean_scene(self, profile: tuple[np.ndarray, np.ndarray] | None, rng: np.random.Generator) -> np.ndarray:
        """The scene before the sensor for this true profile: drawn anew only when the state changed."""
        key = (-1.0,) if profile is None else (float(profile[0][-1]), float(np.max(profile[1])), float(profile[1][1]))
        if key != self._clean_key or self._clean is None:
            radius_m, deflection_m = self._profile_with_noise(profile)
            apex_px = float(np.max(deflection_m)) / self.metres_per_pixel
            window, paste = self._changed_rows(apex_px)
            clean = render_clean(
                radius_m,
                deflection_m,
                pipe_radius_m=self.pipe_radius_m,
                metres_per_pixel=self.metres_per_pixel,
                size_px=self.size_px,
                tilt_rad=self.scene.tilt_rad,
                rim_row_px=self.rim_row_px,
                blur_px=self.scene.blur_px,
                lighting=self.scene.lighting,
                background=self._backdrop if self._backdrop is not None else self.scene.background_grey,
                highlight=self.scene.highlight_grey,
                pipe=self.scene.pipe,
                cut_line=self.scene.cut_line,
                cut_line_px=self.scene.cut_line_px,
                cut_line_level=self._cut_line_level,
                rng=rng,
                rows=window,
            )
            if self._warp is not None:  # through the lens: the whole scene, resampled
                clean = self._warp(clean)
            if window is None or self._clean is None:
                self._clean = clean
            else:  # the rows the new and the old dome touch, blurred; the rest is as it was
                self._clean[paste[0] : paste[1]] = clean[paste[0] - window[0] : paste[1] - window[0]]
            self._clean_key, self._clean_apex_px = key, apex_px
        return self._clean

    def _changed_rows(self, apex_px: float) -> tuple[tuple[int, int] | None, tuple[int, int]]:
        """Return (rows to render, rows to paste) for a new state of apex `apex_px` (px), or
        (None, all rows) for the first scene or through a lens: a new dome changes only the rows it or the old
        one touches (`dome_rows`), and the blur spreads that by its margin; the window
        rendered is one margin wider again, so the rows pasted are the whole frame's."""
        height_px = self.size_px[1]
        if self._clean is None or self._clean_apex_px is None or self._warp is not None:
            return None, (0, height_px)
        rows = [
            dome_rows(
                apex,
                pipe_radius_m=self.pipe_radius_m,
                metres_per_pixel=self.metres_per_pixel,
                height_px=height_px,
                tilt_rad=self.scene.tilt_rad,
                cut_line_px=self.scene.cut_line_px,
                rim_row_px=self.rim_row_px,
            )
            for apex in (apex_px, self._clean_apex_px)
        ]
        margin = blur_margin_px(self.scene.blur_px)
        paste = (max(0, min(r[0] for r in rows) - margin), min(height_px, max(r[1] for r in rows) + margin))
        window = (max(0, paste[0] - margin), min(height_px, paste[1] + margin))
        return window, paste

    def _profile_with_noise(self, profile: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
        plant = self._plant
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
