"""A bad request gets an error reply (or none, as the instrument gives), never a dropped session.

Each simulated instrument gets lines a broken client, a line fault or a fuzzer would
send; after each, the session must still answer the instrument's identity query, and
no handler may have raised.
"""

from __future__ import annotations

import logging
import socket

import pytest

from dea_bench.bench.config import simulated_bench_config
from dea_bench.core.clock import VirtualClock
from dea_bench.simulators import start_simulated_bench

BIG = "9" * 5000  # past Python's int-string limit (4300 digits)
JUNK = [
    BIG,
    f"-{BIG}.{BIG}e{BIG}",
    "nan",
    "1e999999",
    "(@" + BIG + ")",
    "\x00\x01\x02",
    "é" * 300,
    ";;;",
    "?" * 100,
    "A" * 20_000,
]
TEMPLATES = {
    "function_generator": (
        ["SOUR1:FREQ {}", "SOUR1:VOLT:LEV:IMM:OFFS {}", "OUTP1:IMP {}", "{}", "{}?"],
        "*IDN?",
        b"\n",
    ),
    "meter": (["MEAS:VOLT:DC? {},(@101)", "MEAS:VOLT:DC? (@{})", "{}"], "*IDN?", b"\n"),
    "interlock": (["ROUT:CLOS (@{})", "ROUT:CLOS? {}", "{}"], "*IDN?", b"\n"),
    "pressure_head": (["/1 move abs {}", "/{} get pos", "/1 {}", "{}"], "/1 get pos", b"\r\n"),
    "transducer": (["{}", "A{}"], "A", b"\r"),
}


def _port(address: str) -> int:
    return int(address.split("::")[2]) if "::" in address else int(address.rsplit(":", 1)[1])


def _ask(sock: socket.socket, line: str, terminator: bytes) -> bytes:
    sock.sendall(line.encode("utf-8", errors="surrogateescape") + (b"\r" if terminator == b"\r" else b"\n"))
    data = b""
    while not data.endswith(terminator):
        chunk = sock.recv(4096)
        if not chunk:
            raise ConnectionError(f"session dropped after {line[:40]!r}")
        data += chunk
    return data


@pytest.mark.parametrize("instrument", list(TEMPLATES))
def test_junk_never_drops_a_session(instrument: str, caplog: pytest.LogCaptureFixture) -> None:
    templates, identity_query, terminator = TEMPLATES[instrument]
    with start_simulated_bench(simulated_bench_config(), VirtualClock()) as sim:
        with socket.create_connection(("127.0.0.1", _port(sim.addresses[instrument])), timeout=2.0) as sock:
            with caplog.at_level(logging.ERROR, logger="dea_bench.simulators"):
                for template in templates:
                    for junk in JUNK:
                        sock.sendall(template.format(junk).encode("utf-8") + (b"\r" if terminator == b"\r" else b"\n"))
                        reply = _ask(sock, identity_query, terminator)  # still there, still answering
                        assert reply.strip(), (template, junk[:20])
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR], [r.getMessage() for r in caplog.records]
