"""The simulated Zaber stage against Zaber's own library (zaber-motion, over TCP on loopback)
and against the ASCII protocol manual's framing: message IDs, checksums, settings, moves."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest
from zaber_motion import Units
from zaber_motion.ascii import Connection
from zaber_motion.exceptions import CommandFailedException

from dea_bench.core.clock import VirtualClock
from dea_bench.drivers.pressure_head import ZaberReply, parse_zaber_reply
from dea_bench.simulators.bench import SimulatedBench, start_simulated_bench
from dea_bench.simulators.zaber import SPEED_UNITS_PER_STEP_S


@pytest.fixture()
def sim() -> Iterator[SimulatedBench]:
    bench = start_simulated_bench(None, VirtualClock())
    yield bench
    bench.stop()


def port_of(sim: SimulatedBench) -> int:
    return int(sim.addresses["pressure_head"].rsplit(":", 1)[1])


@pytest.fixture()
def connection(sim: SimulatedBench) -> Iterator[Connection]:
    conn = Connection.open_tcp("127.0.0.1", port_of(sim))
    conn.default_request_timeout = 2000
    yield conn
    conn.close()


def test_zaber_motion_detects_and_drives_the_stage(sim: SimulatedBench, connection: Connection) -> None:
    """Zaber's library frames every command with a message ID and a checksum."""
    # Identifying a device looks it up in Zaber's online device database, which a test on
    # loopback cannot reach: detect without it, and work in native units (microsteps).
    devices = connection.detect_devices(identify_devices=False)
    assert [d.device_address for d in devices] == [1]
    axis = devices[0].get_axis(1)
    clock, plant = sim.plant.clock, sim.plant
    assert "WR" in axis.warnings.get_flags()  # not homed since power-up
    axis.home(wait_until_idle=False)
    clock.sleep(plant.settings.sim.stage_travel_steps / plant.stage_speed_steps_per_s)
    axis.wait_until_idle()  # idle at once: the virtual clock has moved the stage home
    assert axis.get_position(Units.NATIVE) == 0
    axis.move_absolute(120_000, Units.NATIVE, wait_until_idle=False)
    assert axis.is_busy()
    clock.sleep(120_000 / plant.stage_speed_steps_per_s + 0.1)
    assert axis.get_position(Units.NATIVE) == 120_000
    assert plant.stage_position_steps == 120_000
    axis.move_relative(-20_000, Units.NATIVE, wait_until_idle=False)
    clock.sleep(20_000 / plant.stage_speed_steps_per_s + 0.1)
    assert axis.get_position(Units.NATIVE) == 100_000
    assert axis.warnings.get_flags() == set()


def test_zaber_motion_reads_settings_and_identity(sim: SimulatedBench, connection: Connection) -> None:
    device = connection.detect_devices(identify_devices=False)[0]
    identity = sim.stage.identity
    assert device.settings.get("deviceid") == identity.device_id
    assert device.settings.get("system.serial") == identity.serial
    assert device.generic_command("get version").data == identity.firmware
    axis = device.get_axis(1)
    speed = axis.settings.get("maxspeed")
    assert speed == pytest.approx(sim.plant.stage_max_speed_steps_per_s * SPEED_UNITS_PER_STEP_S, abs=1)
    axis.settings.set("maxspeed", speed / 2)
    assert sim.plant.stage_max_speed_steps_per_s == pytest.approx(speed / 2 / SPEED_UNITS_PER_STEP_S)
    with pytest.raises(CommandFailedException, match="BADCOMMAND"):
        device.generic_command("fly")


def test_zaber_motion_stops_a_velocity_move(sim: SimulatedBench, connection: Connection) -> None:
    axis = connection.detect_devices(identify_devices=False)[0].get_axis(1)
    axis.move_velocity(1000, Units.NATIVE)  # microsteps/s x 1.6384 in native units
    sim.plant.clock.sleep(2.0)
    assert sim.plant.stage_position_steps == round(2.0 * 1000 / SPEED_UNITS_PER_STEP_S)
    axis.stop(wait_until_idle=False)
    assert not axis.is_busy()
    sim.plant.clock.sleep(2.0)
    assert sim.plant.stage_position_steps == round(2.0 * 1000 / SPEED_UNITS_PER_STEP_S)


def exchange(sim: SimulatedBench, line: bytes, replies: int = 1, timeout_s: float = 2.0) -> list[str]:
    """Send one line on a raw socket; return the reply lines (fewer if none come in time)."""
    with socket.create_connection(("127.0.0.1", port_of(sim)), timeout=timeout_s) as sock:
        sock.sendall(line + b"\n")
        data = b""
        try:
            while data.count(b"\r\n") < replies:
                chunk = sock.recv(4096)
                if not chunk:
                    break
                data += chunk
        except TimeoutError:
            pass
    return [part for part in data.decode("ascii").split("\r\n") if part]


def checksum_holds(line: str) -> bool:
    """The manual's rule, checked independently: the bytes after the first character up to
    the colon, plus the checksum's value, add up to 0 modulo 256."""
    body, cc = line[1:].rsplit(":", 1)
    return (sum(body.encode()) + int(cc, 16)) % 256 == 0


def test_the_manuals_checksum_example_is_accepted(sim: SimulatedBench) -> None:
    assert exchange(sim, b"/1 0 00 get pos:2D") == ["@01 0 00 OK IDLE WR 0"]


def test_a_wrong_checksum_gets_no_reply(sim: SimulatedBench) -> None:
    assert exchange(sim, b"/1 0 00 get pos:2E", timeout_s=0.3) == []


def test_replies_carry_checksums_when_comm_checksum_is_on(sim: SimulatedBench) -> None:
    (line,) = exchange(sim, b"/1 set comm.checksum 1")  # this reply already carries one
    assert line.startswith("@01 0 OK IDLE WR 0:") and checksum_holds(line)
    (line,) = exchange(sim, b"/1 0 7 get deviceid")
    assert line.startswith("@01 0 07 OK IDLE WR 50081:") and checksum_holds(line)
    assert parse_zaber_reply(line) == ZaberReply(1, 0, True, False, "WR", "50081", message_id=7)


@pytest.mark.parametrize(
    "command, reply",
    [
        (b"/1 get limit.min", "@01 0 OK IDLE WR 0"),
        (b"/1 1 get deviceid", "@01 1 RJ IDLE WR DEVICEONLY"),
        (b"/1 set deviceid 5", "@01 0 RJ IDLE WR BADCOMMAND"),
        (b"/1 set maxspeed -3", "@01 0 RJ IDLE WR BADDATA"),
        (b"/1 2 get pos", "@01 2 RJ IDLE WR BADAXIS"),
        (b"/1 move vel x", "@01 0 RJ IDLE WR BADDATA"),
        (b"/1 get system.axiscount", "@01 0 OK IDLE WR 1"),
        (b"/0 get comm.address", "@01 0 OK IDLE WR 1"),
        (b"/", "@01 0 OK IDLE WR 0"),
    ],
)
def test_settings_and_refusals(sim: SimulatedBench, command: bytes, reply: str) -> None:
    assert exchange(sim, command) == [reply]


def test_help_answers_its_reply_then_info_lines(sim: SimulatedBench) -> None:
    lines = exchange(sim, b"/1 0 3 help", replies=4)
    assert lines[0] == "@01 0 03 OK IDLE WR 0"
    assert len(lines) == 4 and all(line.startswith("#01 0 03 ") for line in lines[1:])


def test_limit_max_bounds_the_moves(sim: SimulatedBench) -> None:
    assert exchange(sim, b"/1 set limit.max 50000") == ["@01 0 OK IDLE WR 0"]
    assert exchange(sim, b"/1 move abs 50001") == ["@01 0 RJ IDLE WR BADDATA"]
    assert exchange(sim, b"/1 move max") == ["@01 0 OK BUSY WR 0"]
    sim.plant.clock.sleep(10.0)
    assert exchange(sim, b"/1 get pos") == ["@01 0 OK IDLE WR 50000"]


@pytest.mark.parametrize(
    "reply, expected",
    [
        ("@01 0 12 OK BUSY -- 5", ZaberReply(1, 0, True, True, "--", "5", message_id=12)),
        ("@01 1 OK IDLE NI 5:" + "00", None),  # a wrong checksum is refused
    ],
)
def test_the_driver_parses_ids_and_checks_checksums(reply: str, expected: ZaberReply | None) -> None:
    if expected is not None:
        assert parse_zaber_reply(reply) == expected
        return
    with pytest.raises(Exception, match="checksum"):
        parse_zaber_reply(reply, "/1 get pos")
