"""The simulated camera as an MJPEG-over-HTTP stream on 127.0.0.1, for clients outside the process.

`GET /stream.mjpg` answers `multipart/x-mixed-replace` with one JPEG part per frame, the
form IP cameras serve and OpenCV's `cv2.VideoCapture(url)` opens (with the FFmpeg backend
that opencv-python-headless ships); `GET /frame.jpg` answers one frame. Each frame is
rendered from the plant's dome at the moment it is sent, by a camera of its own (so the
bench's camera keeps its own frame count); a camera_loss fault ends the stream.
"""

from __future__ import annotations

import logging
import socketserver
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2

from dea_bench.core.errors import InstrumentError
from dea_bench.simulators.camera import SimulatedCamera

log = logging.getLogger(__name__)

BOUNDARY = "frame"
STREAM_PATH = "/stream.mjpg"
SNAPSHOT_PATH = "/frame.jpg"
JPEG_QUALITY = 90


class MjpegServer:
    """Serve `camera`'s frames over HTTP on 127.0.0.1:`port` (0 = a free port), at `fps` per client."""

    def __init__(self, camera: SimulatedCamera, *, fps: float = 5.0, port: int = 0) -> None:
        if not (fps > 0):
            raise ValueError(f"camera stream fps {fps!r} must be > 0")
        self._camera = camera
        self._lock = threading.Lock()  # one render at a time: the camera is not thread-safe
        self._interval_s = 1.0 / fps
        self._stopped = threading.Event()
        server = self

        class _Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 (the http.server API)
                server._serve(self)

            def log_message(self, format: str, *args: object) -> None:
                log.debug("camera stream: " + format, *args)

        class _Server(ThreadingHTTPServer):
            daemon_threads = True
            allow_reuse_address = True
            block_on_close = False

        self._server: socketserver.TCPServer = _Server(("127.0.0.1", port), _Handler)
        self.port: int = self._server.server_address[1]
        self._thread = threading.Thread(
            target=self._server.serve_forever, kwargs={"poll_interval": 0.05}, name="sim-camera-stream", daemon=True
        )

    @property
    def url(self) -> str:
        """The stream's address, e.g. http://127.0.0.1:41234/stream.mjpg."""
        return f"http://127.0.0.1:{self.port}{STREAM_PATH}"

    def start(self) -> MjpegServer:
        """Start serving; returns self."""
        self._thread.start()
        log.info("simulated camera streaming at %s", self.url)
        return self

    def _jpeg(self) -> bytes:
        with self._lock:
            frame = self._camera.grab()
        ok, data = cv2.imencode(".jpg", frame.image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            raise InstrumentError("simulated camera stream: JPEG encoding failed")
        return data.tobytes()

    def _serve(self, request: BaseHTTPRequestHandler) -> None:
        path = request.path.split("?", 1)[0]
        if path not in (STREAM_PATH, SNAPSHOT_PATH):
            request.send_error(404, f"try {STREAM_PATH} or {SNAPSHOT_PATH}")
            return
        try:
            if path == SNAPSHOT_PATH:
                data = self._jpeg()
                request.send_response(200)
                request.send_header("Content-Type", "image/jpeg")
                request.send_header("Content-Length", str(len(data)))
                request.end_headers()
                request.wfile.write(data)
                return
            request.send_response(200)
            request.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
            request.send_header("Cache-Control", "no-cache")
            request.end_headers()
            while not self._stopped.is_set():
                data = self._jpeg()
                head = f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(data)}\r\n\r\n"
                request.wfile.write(head.encode("ascii") + data + b"\r\n")
                request.wfile.flush()
                if self._stopped.wait(self._interval_s):
                    break
        except InstrumentError as exc:  # camera lost: the stream simply ends, as a camera's does
            log.info("camera stream ends: %s", exc)
        except OSError:
            pass  # the client went away

    def stop(self) -> None:
        """Stop serving; idempotent."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        if self._thread.is_alive():
            self._server.shutdown()
        self._server.server_close()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
