"""The simulated Zaber stage and pressure transducer through pyserial, on socket:// and on a pty."""

from __future__ import annotations

from collections.abc import Iterator
from types import SimpleNamespace

import pytest
import serial

from dea_bench.core.clock import VirtualClock
from dea_bench.simulators.bench import SimulatedBench, start_simulated_bench
from dea_bench.simulators.config import SimulationConfig
from dea_bench.simulators.transducer import PA_PER_UNIT
from sim_helpers import open_port


@pytest.fixture(params=["socket", "pty"])
def sim(request: pytest.FixtureRequest) -> Iterator[SimulatedBench]:
    bench = start_simulated_bench(None, VirtualClock(), serial_mode=request.param)
    yield bench
    bench.stop()


def ask_zaber(port: serial.SerialBase, command: str) -> str:
    port.write(command.encode("ascii") + b"\n")
    line = port.read_until(b"\r\n")
    assert line.endswith(b"\r\n"), f"no reply to {command!r}: {line!r}"
    return line[:-2].decode("ascii")


def test_zaber_protocol(sim: SimulatedBench) -> None:
    clock = sim.plant.clock
    with open_port(sim.addresses["pressure_head"], 115200) as port:
        assert ask_zaber(port, "/1 get pos") == "@01 0 OK IDLE WR 0"
        assert ask_zaber(port, "/1 warnings") == "@01 0 OK IDLE WR 01 WR"
        assert ask_zaber(port, "/1 home") == "@01 0 OK BUSY WR 0"
        clock.sleep(1e3)
        assert ask_zaber(port, "/1 warnings") == "@01 0 OK IDLE -- 00"
        assert ask_zaber(port, "/1 move abs 10000") == "@01 0 OK BUSY -- 0"
        speed = sim.plant.stage_speed_steps_per_s
        clock.sleep(0.5 * 10000 / speed)
        reply = ask_zaber(port, "/1 get pos").split()
        assert reply[:5] == ["@01", "0", "OK", "BUSY", "--"]
        assert int(reply[5]) == round(0.5 * 10000)
        clock.sleep(10000 / speed)
        assert ask_zaber(port, "/1 get pos") == "@01 0 OK IDLE -- 10000"


def test_zaber_stop_sets_ni_and_warnings_clear_clears_it(sim: SimulatedBench) -> None:
    clock = sim.plant.clock
    with open_port(sim.addresses["pressure_head"], 115200) as port:
        ask_zaber(port, "/1 home")
        clock.sleep(1e3)
        ask_zaber(port, "/1 move abs 100000")
        clock.sleep(1.0)
        assert ask_zaber(port, "/1 stop").split()[4] == "NI"
        assert ask_zaber(port, "/1 warnings clear") == "@01 0 OK IDLE NI 01 NI"
        assert ask_zaber(port, "/1 warnings") == "@01 0 OK IDLE -- 00"
        assert ask_zaber(port, "/1 estop") == "@01 0 OK IDLE -- 0"


@pytest.mark.parametrize("serial_mode", ["socket", "pty"])
def test_zaber_before_homing_counts_from_power_up_and_stalls_at_the_end(serial_mode: str) -> None:
    """Unhomed, the controller reads 0 wherever the stage is: a long move runs into the end."""
    travel = SimulationConfig().stage_travel_steps
    config = SimpleNamespace(simulation=SimulationConfig(start_steps=travel // 2))  # powered up mid-travel
    with (
        start_simulated_bench(config, VirtualClock(), serial_mode=serial_mode) as sim,
        open_port(sim.addresses["pressure_head"], 115200) as port,
    ):
        clock, plant = sim.plant.clock, sim.plant
        assert ask_zaber(port, "/1 get pos") == "@01 0 OK IDLE WR 0"
        assert ask_zaber(port, f"/1 move abs {travel}").startswith("@01 0 OK BUSY WR")
        clock.sleep(2 * travel / plant.stage_speed_steps_per_s)
        assert ask_zaber(port, "/1 warnings") == "@01 0 OK IDLE FS 02 FS WR"
        assert ask_zaber(port, "/1 get pos") == f"@01 0 OK IDLE FS {travel // 2}"


@pytest.mark.parametrize(
    "command, reason",
    [
        ("/1 move abs -5", "BADDATA"),
        ("/1 move abs 99999999", "BADDATA"),
        ("/1 move abs x", "BADDATA"),
        ("/1 get speedish", "BADCOMMAND"),
        ("/1 fly", "BADCOMMAND"),
    ],
)
def test_zaber_rejections(sim: SimulatedBench, command: str, reason: str) -> None:
    with open_port(sim.addresses["pressure_head"], 115200) as port:
        assert ask_zaber(port, command) == f"@01 0 RJ IDLE WR {reason}"


def test_zaber_ignores_other_devices_and_non_commands(sim: SimulatedBench) -> None:
    with open_port(sim.addresses["pressure_head"], 115200) as port:
        port.timeout = 0.2
        port.write(b"/2 get pos\nhello\n")
        assert port.read_until(b"\r\n") == b""
        port.timeout = 1.0
        assert ask_zaber(port, "/01 get pos").startswith("@01 0 OK")


def test_transducer_reads_the_plant_pressure(sim: SimulatedBench) -> None:
    plant = sim.plant
    plant.stage_home()
    plant.clock.sleep(1e3)
    plant.stage_move_abs(600_000)
    plant.clock.sleep(1e3)
    with open_port(sim.addresses["transducer"], 19200) as port:
        port.write(b"A\r")
        line = port.read_until(b"\r")
        assert line.endswith(b"\r")
        tokens = line[:-1].decode().split()
        assert tokens[0] == "A" and tokens[2] == sim.transducer.unit
        noise_pa = 6 * plant.settings.sim.pressure_noise_pa
        assert float(tokens[1]) * PA_PER_UNIT[tokens[2]] == pytest.approx(plant.pressure_pa, abs=noise_pa)
        port.write(b"AX\r")
        assert port.read_until(b"\r") == b"A ?\r"
        port.timeout = 0.2
        port.write(b"B\r")
        assert port.read_until(b"\r") == b""


def test_stop_is_idempotent_and_joins_every_thread() -> None:
    bench = start_simulated_bench(None, VirtualClock(), serial_mode="pty")
    with open_port(bench.addresses["pressure_head"], 115200) as port:
        assert ask_zaber(port, "/1 get pos").startswith("@01")
        bench.stop()
    bench.stop()
    assert not any(server.running for server in bench.servers.values())
