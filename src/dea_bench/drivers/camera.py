"""Cameras: a live OpenCV capture, and replay of recorded images or video.

Every frame carries the bench clock's time when it was grabbed and a running index,
so a measurement can be matched to the setpoints in force at that moment.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from dea_bench.core.clock import Clock
from dea_bench.core.errors import InstrumentError

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class Frame:
    """One image (uint8, gray HxW or BGR HxWx3), the bench time it was grabbed (s), its index."""

    image: np.ndarray
    timestamp_s: float
    index: int


class Camera(Protocol):
    """Anything that yields frames."""

    def grab(self) -> Frame:
        """Return the next frame; InstrumentError if there is none."""
        ...

    def make_safe(self) -> None:
        """Bring the camera to a safe state (nothing to do for a passive camera)."""
        ...

    def close(self) -> None:
        """Release the device or file."""
        ...


def as_frame_image(image: Any, source: str) -> np.ndarray:
    """Check an image is uint8 gray or BGR; drop an alpha channel; else InstrumentError."""
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        raise InstrumentError(f"camera {source}: frame is not an 8-bit image")
    if image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)) or image.size == 0:
        raise InstrumentError(f"camera {source}: frame of shape {image.shape} is not gray or BGR")
    return image


class _CaptureCamera:
    """Shared frame counting and closing for the cameras."""

    def __init__(self, source: str, clock: Clock) -> None:
        self.source = source
        self._clock = clock
        self._next_index = 0
        self._closed = False

    def _frame(self, image: Any) -> Frame:
        frame = Frame(as_frame_image(image, self.source), self._clock.now(), self._next_index)
        self._next_index += 1
        return frame

    def _require_open(self) -> None:
        if self._closed:
            raise InstrumentError(f"camera {self.source}: closed")

    def make_safe(self) -> None:
        """Nothing to do: a camera holds no energy. Does not close it."""


class OpenCVCamera(_CaptureCamera):
    """A camera (or stream) opened with `cv2.VideoCapture` by device index or URL."""

    def __init__(
        self, index_or_url: int | str, clock: Clock, width: int | None = None, height: int | None = None
    ) -> None:
        super().__init__(str(index_or_url), clock)
        self._capture = cv2.VideoCapture(index_or_url)
        if not self._capture.isOpened():
            self._capture.release()
            raise InstrumentError(f"camera {self.source}: cannot be opened by OpenCV")
        if width is not None:
            self._capture.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        if height is not None:
            self._capture.set(cv2.CAP_PROP_FRAME_HEIGHT, height)

    def describe(self) -> dict[str, object]:
        """The source, OpenCV's backend and the frame size it reports, for the run's record."""
        return {
            "source": self.source,
            "backend": self._capture.getBackendName(),
            "width_px": int(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            "height_px": int(self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        }

    def grab(self) -> Frame:
        """Read the next frame; a failed read raises InstrumentError."""
        self._require_open()
        ok, image = self._capture.read()
        if not ok or image is None:
            raise InstrumentError(f"camera {self.source}: frame {self._next_index} could not be read")
        return self._frame(image)

    def close(self) -> None:
        """Release the capture (idempotent)."""
        if not self._closed:
            self._closed = True
            self._capture.release()


class ReplayCamera(_CaptureCamera):
    """Replay a folder of images (in sorted file-name order) or a video file.

    Timestamps come from the clock at each grab, as for a live camera. When the
    recording runs out, `grab` raises InstrumentError (or starts over with `loop`).
    """

    def __init__(self, path: Path | str, clock: Clock, loop: bool = False) -> None:
        path = Path(path)
        super().__init__(str(path), clock)
        self.loop = loop
        self._files: list[Path] = []
        self._capture: Any = None
        self._position = 0
        if path.is_dir():
            self._files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not self._files:
                suffixes = ", ".join(IMAGE_SUFFIXES)
                raise InstrumentError(f"camera {self.source}: no images ({suffixes}) in the folder")
        elif path.is_file():
            self._capture = cv2.VideoCapture(str(path))
            if not self._capture.isOpened():
                self._capture.release()
                raise InstrumentError(f"camera {self.source}: not a video OpenCV can read")
        else:
            raise InstrumentError(f"camera {self.source}: no such folder or video file")

    def describe(self) -> dict[str, object]:
        """The recording replayed, for the run's record."""
        count = len(self._files) if self._files else int(self._capture.get(cv2.CAP_PROP_FRAME_COUNT))
        return {"source": self.source, "kind": "replay", "frames": count}

    def grab(self) -> Frame:
        """Return the next recorded frame."""
        self._require_open()
        image = self._next_from_folder() if self._files else self._next_from_video()
        return self._frame(image)

    def _next_from_folder(self) -> np.ndarray:
        if self._position >= len(self._files):
            if not self.loop:
                raise InstrumentError(f"camera {self.source}: replay ended after {len(self._files)} images")
            self._position = 0
        file = self._files[self._position]
        self._position += 1
        image = cv2.imread(str(file), cv2.IMREAD_ANYCOLOR)
        if image is None:
            raise InstrumentError(f"camera {self.source}: cannot read image {file.name}")
        return image

    def _next_from_video(self) -> np.ndarray:
        ok, image = self._capture.read()
        if not ok and self.loop and self._position > 0:
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            self._position = 0
            ok, image = self._capture.read()
        if not ok or image is None:
            raise InstrumentError(f"camera {self.source}: replay ended after {self._position} frames")
        self._position += 1
        return image

    def close(self) -> None:
        """Release the video file (idempotent)."""
        if not self._closed:
            self._closed = True
            if self._capture is not None:
                self._capture.release()


def open_camera(source: int | str, clock: Clock, width: int | None = None, height: int | None = None) -> Camera:
    """Open `source`: a device index or URL live, an existing folder or file as a replay."""
    if isinstance(source, str) and Path(source).exists():
        return ReplayCamera(source, clock)
    return OpenCVCamera(source, clock, width, height)
