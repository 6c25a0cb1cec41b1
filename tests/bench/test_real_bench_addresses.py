"""The real-bench example refuses to run until its addresses are edited, and a real bench whose
instruments do not identify themselves fails to open, naming the address and the reply."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from dea_bench.bench.config import BenchConfig, load_bench
from dea_bench.bench.open import open_bench
from dea_bench.cli import main
from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import ConfigError, InstrumentError, InstrumentTimeout
from dea_bench.simulators.serial_server import TcpLineServer

REPO = Path(__file__).resolve().parents[2]
REAL_BENCH = REPO / "benches" / "real-bench.toml"
ADDRESS_FIELDS = ["function_generator.address", "meter.address", "pressure_head.address", "transducer.address"]


def test_the_shipped_real_bench_is_refused_naming_every_address() -> None:
    with pytest.raises(ConfigError) as info:
        load_bench(REAL_BENCH)
    lines = [line for line in str(info.value).splitlines() if "edit this address" in line]
    for field in ADDRESS_FIELDS:
        assert sum(field in line for line in lines) == 1, field
    assert all(line.startswith(str(REAL_BENCH)) for line in lines)


def test_check_refuses_it_with_one_line_per_address(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["check", str(REPO / "protocols" / "default-sweep.toml"), "--bench", str(REAL_BENCH)])
    err = capsys.readouterr().err
    assert code == 2
    assert "Traceback" not in err
    assert len([line for line in err.splitlines() if "edit this address" in line]) == len(ADDRESS_FIELDS)


def edited(tmp_path: Path, addresses: list[str]) -> Path:
    """The example with its placeholder addresses replaced, in order."""
    pattern = re.compile(r'^address = "EDIT-ME[^"]*"', flags=re.MULTILINE)
    text = REAL_BENCH.read_text()
    assert len(pattern.findall(text)) == len(addresses)
    replacements = iter(addresses)
    text = pattern.sub(lambda match: f'address = "{next(replacements)}"', text)
    path = tmp_path / "my-bench.toml"
    path.write_text(text)
    return path


def test_an_edited_copy_loads(tmp_path: Path) -> None:
    path = edited(
        tmp_path,
        ["USB0::0x0699::0x034A::C012345::INSTR", "TCPIP0::10.0.0.7::5025::SOCKET", "/dev/ttyUSB0", "/dev/ttyUSB1"],
    )
    config = load_bench(path)
    assert config.function_generator.address == "USB0::0x0699::0x034A::C012345::INSTR"


def test_a_half_edited_address_is_still_a_placeholder(tmp_path: Path) -> None:
    path = edited(
        tmp_path,
        ["USB0::0x0699::<product id>::C012345::INSTR", "TCPIP0::10.0.0.7::5025::SOCKET", "/dev/ttyUSB0", "COM3"],
    )
    with pytest.raises(ConfigError, match=r"function_generator.address = .*edit this address"):
        load_bench(path)


class Garbage:
    """An instrument that answers every line with junk."""

    def handle_line(self, line: str) -> str | None:
        return "HELLO from the coffee machine"


class Silent:
    """An instrument that never answers."""

    def handle_line(self, line: str) -> str | None:
        return None


def real_bench(tmp_path: Path, generator_address: str) -> BenchConfig:
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "0.png"), np.zeros((48, 64), np.uint8))
    return BenchConfig.model_validate(
        {
            "function_generator": {"address": generator_address, "timeout_s": 0.3},
            "pressure_head": {"mode": "manual"},
            "camera": {"source": str(frames)},
        }
    )


@pytest.mark.parametrize(
    "handler, error, reply_shown",
    [(Garbage(), InstrumentError, "HELLO from the coffee machine"), (Silent(), InstrumentTimeout, "within 0.3 s")],
)
def test_an_instrument_that_does_not_identify_fails_the_open(
    tmp_path: Path, handler: object, error: type, reply_shown: str
) -> None:
    server = TcpLineServer(handler, name="impostor").start()
    address = f"TCPIP0::127.0.0.1::{server.port}::SOCKET"
    try:
        with pytest.raises(error) as info:
            open_bench(real_bench(tmp_path, address), VirtualClock(), ask=lambda prompt: "yes")
    finally:
        server.stop()
    message = str(info.value)
    assert address in message and "did not identify itself" in message and reply_shown in message
