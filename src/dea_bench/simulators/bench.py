"""Start the whole simulated bench: the plant and every simulated instrument on loopback.

`start_simulated_bench(config, clock, specimen)` reads what it needs from the bench
config duck-typed (so it works with any object carrying the bench file's sections, or
None for the built-in bench), starts the servers on free 127.0.0.1 ports in daemon
threads and returns their addresses, the plant and the in-process camera.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

from dea_bench.core.bench_defaults import CAMERA_HEIGHT_PX, CAMERA_WIDTH_PX
from dea_bench.core.clock import Clock
from dea_bench.core.lens import Lens
from dea_bench.model.membrane import Membrane
from dea_bench.simulators.afg import SimulatedAFG3000
from dea_bench.simulators.camera import SimulatedCamera
from dea_bench.simulators.camera_stream import MjpegServer
from dea_bench.simulators.in_process import InProcessTransport
from dea_bench.simulators.interlock import SimulatedRelayUnit
from dea_bench.simulators.meter import MonitorWiring, SimulatedDaq
from dea_bench.simulators.plant import Plant, PlantSettings
from dea_bench.simulators.serial_server import PtyLineServer, TcpLineServer
from dea_bench.simulators.transducer import SimulatedPressureTransducer
from dea_bench.simulators.zaber import SimulatedZaberStage

if TYPE_CHECKING:
    from dea_bench.bench.config import BenchConfig

log = logging.getLogger(__name__)

SerialMode = Literal["socket", "pty"]


@dataclass
class SimulatedBench:
    """The running simulated bench. `addresses` maps instrument name -> address."""

    plant: Plant
    camera: SimulatedCamera
    addresses: dict[str, str]
    generator: SimulatedAFG3000
    meter: SimulatedDaq
    stage: SimulatedZaberStage
    transducer: SimulatedPressureTransducer
    relay_unit: SimulatedRelayUnit | None = None
    servers: dict[str, TcpLineServer | PtyLineServer] = field(default_factory=dict)
    camera_stream: MjpegServer | None = None
    _stop_lock: threading.Lock = field(default_factory=threading.Lock)
    _stopped: bool = False

    def in_process_transport(self, instrument: str, timeout_s: float) -> InProcessTransport:
        """A new in-process session to the simulated `instrument` ("meter"), through its fault gate."""
        devices = {"meter": self.meter}
        device = devices[instrument]
        make_session = getattr(device, "session", None)
        handler = make_session() if callable(make_session) else device
        return InProcessTransport(handler, self.plant.gate(instrument), f"{instrument} (in-process)", timeout_s)

    def stop(self) -> None:
        """Stop every server and join its threads; idempotent."""
        with self._stop_lock:
            if self._stopped:
                return
            self._stopped = True
        # Stop the servers side by side: each waits for its accept loop's next poll.
        stoppers = [
            threading.Thread(target=self._stop_one, args=(name, server), daemon=True)
            for name, server in self.servers.items()
        ]
        for thread in stoppers:
            thread.start()
        for thread in stoppers:
            thread.join()
        if self.camera_stream is not None:
            self._stop_one("camera stream", self.camera_stream)
        self.camera.close()

    @staticmethod
    def _stop_one(name: str, server: TcpLineServer | PtyLineServer | MjpegServer) -> None:
        try:
            server.stop()
        except Exception:  # keep going: every server must be stopped
            log.exception("stopping the simulated %s failed", name)

    def __enter__(self) -> SimulatedBench:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _section_value(section: Any, names: tuple[str, ...], default: Any) -> Any:
    for name in names:
        value = getattr(section, name, None)
        if value is not None:
            return value
    return default


def monitor_wiring(config: Any) -> MonitorWiring:
    """Read the amplifier's monitor channels and scales from a bench config (duck-typed)."""
    amplifier = getattr(config, "amplifier", None)
    voltage = getattr(amplifier, "voltage_monitor", None)
    current = getattr(amplifier, "current_monitor", None)
    default = MonitorWiring()
    return MonitorWiring(
        voltage_channel=int(_section_value(voltage, ("channel",), default.voltage_channel)),
        volts_per_kv=float(_section_value(voltage, ("volts_per_kv", "scale"), default.volts_per_kv)),
        current_channel=int(_section_value(current, ("channel",), default.current_channel)),
        volts_per_ua=float(_section_value(current, ("volts_per_ua", "scale"), default.volts_per_ua)),
    )


def true_lens(scene: Any, camera_section: Any, size_px: tuple[int, int]) -> Lens | None:
    """The lens the simulated camera draws: [simulation.camera]'s, else the bench's [camera]'s
    (the camera the bench file describes), else None (an ideal lens)."""
    for section in (scene, camera_section):
        if section is not None and getattr(section, "distorts", False):
            lens: Lens | None = section.lens(*size_px)
            return lens
    return None


@dataclass(frozen=True)
class SimulatedInstrument:
    """One simulated instrument served on loopback: `name` (its bench-file section and its key in
    the addresses, as in the bench's instrument registry, `dea_bench.bench.registry`);
    `make(plant, config)` the device that answers its lines, reading its section of the bench
    config (duck-typed; None for the built-in bench); `line` how a driver reaches it ("visa": a
    VISA TCPIP socket resource; "serial": a serial port, here a TCP socket or a pty);
    `terminator` the end of its replies; `fitted(plant)` whether this bench has one."""

    name: str
    make: Callable[[Plant, Any], Any]
    line: Literal["visa", "serial"]
    terminator: bytes
    fitted: Callable[[Plant], bool] = lambda plant: True


def _setting(config: Any, section: str, names: tuple[str, ...], default: Any) -> Any:
    return _section_value(getattr(config, section, None), names, default)


def _make_transducer(plant: Plant, config: Any) -> SimulatedPressureTransducer:
    return SimulatedPressureTransducer(
        plant,
        unit=str(_setting(config, "transducer", ("unit",), "kPa")),
        unit_id=str(_setting(config, "transducer", ("unit_id",), "A")),
    )


# Every simulated instrument with an address. A new instrument is one entry here beside its
# entry in the registry (a test holds the two lists equal); the camera is in-process.
SIMULATED: tuple[SimulatedInstrument, ...] = (
    SimulatedInstrument(
        "function_generator",
        lambda plant, c: SimulatedAFG3000(plant, drive_channel=int(_setting(c, "function_generator", ("channel",), 1))),
        "visa",
        b"\n",
    ),
    SimulatedInstrument("meter", lambda plant, c: SimulatedDaq(plant, monitor_wiring(c)), "visa", b"\n"),
    SimulatedInstrument(
        "interlock",
        lambda plant, c: SimulatedRelayUnit(plant, wired_channel=int(_setting(c, "interlock", ("channel",), 201))),
        "visa",
        b"\n",
        fitted=lambda plant: plant.settings.interlock_fitted,
    ),
    SimulatedInstrument(
        "pressure_head",
        lambda plant, c: SimulatedZaberStage(plant, device=int(_setting(c, "pressure_head", ("device",), 1))),
        "serial",
        b"\r\n",
    ),
    SimulatedInstrument("transducer", _make_transducer, "serial", b"\r"),
)


def start_simulated_bench(
    config: BenchConfig | Any | None,
    clock: Clock,
    specimen: Membrane | None = None,
    *,
    serial_mode: SerialMode = "socket",
    camera_stream: bool = False,
    camera_fps: float = 5.0,
) -> SimulatedBench:
    """Start the plant and every simulated instrument; serial devices on TCP or a pty; with
    `camera_stream` also the camera as an MJPEG stream (`addresses["camera"]`, an http URL)."""
    plant = Plant(PlantSettings.from_bench(config, specimen), clock)
    devices = {entry.name: entry.make(plant, config) for entry in SIMULATED if entry.fitted(plant)}
    camera_section = getattr(config, "camera", None)
    size_px = (
        int(_section_value(camera_section, ("width", "width_px"), CAMERA_WIDTH_PX)),
        int(_section_value(camera_section, ("height", "height_px"), CAMERA_HEIGHT_PX)),
    )
    camera = SimulatedCamera(
        plant,
        clock,
        width_px=size_px[0],
        height_px=size_px[1],
        lens=true_lens(plant.settings.sim.camera, camera_section, size_px),
    )
    servers: dict[str, TcpLineServer | PtyLineServer] = {}
    addresses: dict[str, str] = {}
    try:
        for entry in SIMULATED:
            if entry.name not in devices:
                continue
            device, gate = devices[entry.name], plant.gate(entry.name)
            server: TcpLineServer | PtyLineServer
            if entry.line == "serial" and serial_mode == "pty":
                server = PtyLineServer(device, name=entry.name, out_terminator=entry.terminator, gate=gate)
            else:
                server = TcpLineServer(device, name=entry.name, out_terminator=entry.terminator, gate=gate)
            servers[entry.name] = server.start()
            if entry.line == "serial":  # a serial fault (a dropped line) acts on the server
                plant.faults.register_server(entry.name, server)
            if isinstance(server, PtyLineServer):
                addresses[entry.name] = server.address
            elif entry.line == "visa":
                addresses[entry.name] = f"TCPIP0::127.0.0.1::{server.port}::SOCKET"
            else:
                addresses[entry.name] = f"socket://127.0.0.1:{server.port}"
    except BaseException:
        for started in servers.values():
            started.stop()
        raise
    stream = None
    if camera_stream:
        # A camera of its own, rendering on demand: no bench time passes per frame.
        scene = camera.scene.model_copy(update={"frame_interval_s": 0.0})
        stream_camera = SimulatedCamera(
            plant, clock, width_px=camera.size_px[0], height_px=camera.size_px[1], scene=scene, lens=camera.lens
        )
        try:
            stream = MjpegServer(stream_camera, fps=camera_fps).start()
        except BaseException:
            for started in servers.values():
                started.stop()
            raise
        addresses["camera"] = stream.url
    log.info("simulated bench up: %s", addresses)
    return SimulatedBench(
        plant=plant,
        camera=camera,
        addresses=addresses,
        generator=devices["function_generator"],
        meter=devices["meter"],
        stage=devices["pressure_head"],
        transducer=devices["transducer"],
        relay_unit=devices.get("interlock"),
        servers=servers,
        camera_stream=stream,
    )
