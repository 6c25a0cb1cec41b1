"""`dea-bench sim serve [--bench FILE]`: serve the simulated instruments on loopback.

Prints one JSON line with the instruments' addresses (the camera as an MJPEG stream URL that
`cv2.VideoCapture` opens), then serves on real time until
Ctrl-C or SIGTERM, stops every server and exits 0.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from types import FrameType

from dea_bench.commands.about import about
from dea_bench.commands.paths import existing_file
from dea_bench.core.clock import RealClock

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("sim", help="the simulated bench", **about("sim"))
    actions = parser.add_subparsers(dest="sim_command", required=True)
    serve = actions.add_parser("serve", help="serve the simulated instruments on 127.0.0.1", **about("sim serve"))
    serve.add_argument(
        "--bench",
        type=existing_file("bench file", (".toml",)),
        default=None,
        help="bench file (default: the built-in simulated bench)",
    )
    serve.add_argument(
        "--serial",
        choices=("socket", "pty"),
        default="socket",
        help="serve the stage and transducer on TCP (socket://) or on ptys",
    )
    serve.add_argument(
        "--camera-fps", type=float, default=5.0, help="frames per second of the MJPEG camera stream (default 5)"
    )
    serve.set_defaults(handler=_serve)


def _serve(args: argparse.Namespace) -> int:
    from dea_bench.bench.config import load_bench
    from dea_bench.core.errors import UsageError
    from dea_bench.simulators import start_simulated_bench

    if not (0 < args.camera_fps <= 60):
        raise UsageError(f"--camera-fps {args.camera_fps!r}: must be > 0 and at most 60")
    config = load_bench(args.bench)
    stop = threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = signal.signal(signal.SIGTERM, _on_signal)
    bench = start_simulated_bench(
        config, RealClock(), serial_mode=args.serial, camera_stream=True, camera_fps=args.camera_fps
    )
    try:
        print(json.dumps(bench.addresses), flush=True)  # the command's output: one line
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        bench.stop()
        signal.signal(signal.SIGTERM, previous)
    log.info("simulated bench stopped")
    sys.stdout.flush()
    return 0
