"""The transports through the real pyvisa-py and pyserial stacks, against tiny in-test servers."""

import logging
import socket
import threading

import pytest
import serial

from dea_bench.core.errors import InstrumentError, InstrumentTimeout
from dea_bench.drivers.transport import SerialTransport, is_serial_address, open_serial, open_transport, open_visa

SHORT_TIMEOUT_S = 0.15  # real sockets: the only waiting in these tests is this timeout


class LineServer:
    """Accept one TCP connection; answer each line `terminator`-split through `replies`.

    `replies` maps a received command to its raw reply bytes; None = stay silent;
    the command "DROP" closes the connection.
    """

    def __init__(self, replies: dict[str, bytes | None], terminator: bytes) -> None:
        self.received: list[str] = []
        self.late_reply_sent = threading.Event()
        self._replies = replies
        self._terminator = terminator
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.port = self._listener.getsockname()[1]
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        try:
            conn, _ = self._listener.accept()
        except OSError:  # closed by the test before any client connected
            return
        buffer = b""
        with conn:
            while True:
                data = conn.recv(4096)
                if not data:
                    return
                buffer += data
                while self._terminator in buffer:
                    line, buffer = buffer.split(self._terminator, 1)
                    command = line.decode()
                    self.received.append(command)
                    if command == "DROP":
                        return
                    reply = self._replies.get(command)
                    if isinstance(reply, tuple):  # (delay_s, bytes): a reply that comes late
                        threading.Timer(reply[0], self._send_late, (conn, reply[1])).start()
                    elif reply is not None:
                        conn.sendall(reply)

    def _send_late(self, conn: socket.socket, reply: bytes) -> None:
        conn.sendall(reply)
        self.late_reply_sent.set()

    def close(self) -> None:
        self._listener.close()
        self._thread.join(timeout=2)


@pytest.fixture
def scpi_server():
    server = LineServer(
        {
            "*IDN?": b"TEKTRONIX,AFG3022C,C012345,SCPI:99.0 FV:3.1.2\n",
            "OUTPut1:IMPedance?": b"9.9E+37\n",
            "BAD?": b"\xff\xfe\n",
            "SLOW?": (0.2, b"late\n"),
        },
        b"\n",
    )
    yield server
    server.close()


def visa(server: LineServer, timeout_s: float = 1.0):
    return open_visa(f"TCPIP0::127.0.0.1::{server.port}::SOCKET", name="function generator", timeout_s=timeout_s)


def test_visa_round_trip_through_pyvisa_py(scpi_server, caplog):
    transport = visa(scpi_server)
    with caplog.at_level(logging.DEBUG, logger="dea_bench.drivers.transport"):
        assert transport.query("*IDN?") == "TEKTRONIX,AFG3022C,C012345,SCPI:99.0 FV:3.1.2"
        transport.write("OUTPut1:IMPedance INFinity")
        assert transport.query("OUTPut1:IMPedance?") == "9.9E+37"
    transport.close()
    # The bytes on the wire, newline-terminated, exactly as sent.
    assert scpi_server.received == ["*IDN?", "OUTPut1:IMPedance INFinity", "OUTPut1:IMPedance?"]
    # Traffic logged once per message, in both directions.
    logged = [r.getMessage() for r in caplog.records]
    assert logged.count("function generator <- '*IDN?'") == 1
    assert sum("-> '9.9E+37'" in m for m in logged) == 1


def test_visa_timeout_names_instrument_and_command(scpi_server):
    transport = visa(scpi_server, SHORT_TIMEOUT_S)
    with pytest.raises(InstrumentTimeout, match=r"function generator: no reply to 'SILENT\?' within 0.15 s"):
        transport.query("SILENT?")
    transport.close()


def test_visa_late_reply_after_a_timeout_is_not_taken_for_the_next_answer(scpi_server):
    transport = visa(scpi_server, SHORT_TIMEOUT_S)
    with pytest.raises(InstrumentTimeout):
        transport.query("SLOW?")
    assert scpi_server.late_reply_sent.wait(timeout=2)  # the late reply is now in our buffer
    assert transport.query("*IDN?").startswith("TEKTRONIX,AFG3022C")
    transport.close()


@pytest.mark.parametrize("where", ["_read", "_write"])
def test_visa_reply_to_an_interrupted_query_is_not_taken_for_the_next_answer(scpi_server, monkeypatch, where):
    # Ctrl-C or SIGTERM lands while a query waits for its reply, or just after its bytes
    # went out but before write() returned; make_safe then queries the same instrument
    # and must not read the late reply as its own answer.
    transport = visa(scpi_server)
    real = getattr(transport, where)
    interrupt = iter([True])

    def interrupted(*args):
        result = real(*args) if where == "_write" else None
        if next(interrupt, False):
            raise KeyboardInterrupt()
        return result if where == "_write" else real()

    monkeypatch.setattr(transport, where, interrupted)
    with pytest.raises(KeyboardInterrupt):
        transport.query("SLOW?")
    assert scpi_server.late_reply_sent.wait(timeout=2)
    assert transport.query("*IDN?").startswith("TEKTRONIX,AFG3022C")
    transport.close()


def test_visa_link_closed_by_the_instrument_fails_the_next_command_instead_of_hanging(scpi_server):
    transport = visa(scpi_server, SHORT_TIMEOUT_S)
    with pytest.raises(InstrumentError):
        transport.query("DROP")  # the instrument hangs up instead of answering
    outcome: list[BaseException | str] = []

    def next_command():
        try:
            outcome.append(transport.query("*IDN?"))
        except BaseException as exc:  # noqa: BLE001 - the test inspects it
            outcome.append(exc)

    worker = threading.Thread(target=next_command, daemon=True)
    worker.start()
    worker.join(timeout=5)
    assert not worker.is_alive(), "the command after a dropped link hung"
    assert isinstance(outcome[0], InstrumentError)
    transport.close()


def test_visa_socket_sessions_send_without_nagle_delay(scpi_server):
    # A write followed by a query would otherwise wait ~40 ms for a delayed ACK.
    transport = visa(scpi_server)
    resource = transport._resource
    sock = resource.visalib.sessions[resource.session].interface
    assert sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY) == 1
    transport.close()


def test_visa_closed_port_raises_instrument_error(scpi_server):
    transport = visa(scpi_server)
    transport.close()
    transport.close()  # idempotent
    with pytest.raises(InstrumentError, match=r"closed.*'\*IDN\?' not sent"):
        transport.query("*IDN?")


def test_visa_undecodable_reply_is_an_instrument_error(scpi_server):
    transport = visa(scpi_server)
    with pytest.raises(InstrumentError, match="BAD"):
        transport.query("BAD?")
    transport.close()


def test_visa_unreachable_address_is_an_instrument_error():
    # pyvisa-py may defer the connection error to the first message; either way it is ours.
    with pytest.raises(InstrumentError, match=r"meter: .*(cannot open|refused)"):
        open_visa("TCPIP0::127.0.0.1::1::SOCKET", name="meter", timeout_s=SHORT_TIMEOUT_S).query("*IDN?")


def test_visa_unknown_resource_string_is_an_instrument_error():
    with pytest.raises(InstrumentError, match="cannot open 'NOT-A-RESOURCE'"):
        open_visa("NOT-A-RESOURCE", name="meter")


@pytest.fixture
def zaber_server():
    server = LineServer({"/1 get pos": b"@01 0 OK IDLE -- 42\r\n", "/1 half": b"@01 0 OK"}, b"\n")
    yield server
    server.close()


def serial_to(server: LineServer, timeout_s: float = 1.0) -> SerialTransport:
    return open_serial(
        f"socket://127.0.0.1:{server.port}",
        name="pressure-head stage",
        baudrate=115200,
        timeout_s=timeout_s,
        write_termination="\n",
        read_termination="\r\n",
    )


def test_serial_round_trip_over_socket_url(zaber_server):
    transport = serial_to(zaber_server)
    assert transport.query("/1 get pos") == "@01 0 OK IDLE -- 42"
    transport.close()
    assert zaber_server.received == ["/1 get pos"]
    zaber_server._thread.join(timeout=2)
    assert not zaber_server._thread.is_alive()  # close() really closed the socket: the peer saw EOF
    transport.close()
    with pytest.raises(InstrumentError, match="closed"):
        transport.query("/1 get pos")


def test_serial_timeout_and_incomplete_reply(zaber_server):
    transport = serial_to(zaber_server, SHORT_TIMEOUT_S)
    with pytest.raises(InstrumentTimeout, match=r"pressure-head stage: no reply to '/1 silent' within 0.15 s"):
        transport.query("/1 silent")
    with pytest.raises(InstrumentTimeout, match=r"incomplete reply to '/1 half'.*@01 0 OK"):
        transport.query("/1 half")
    transport.close()


def test_serial_disconnect_is_an_instrument_error(zaber_server):
    transport = serial_to(zaber_server)
    transport.write("DROP")
    with pytest.raises(InstrumentError) as info:
        transport.read()
    assert not isinstance(info.value, InstrumentTimeout)
    assert "DROP" in str(info.value)
    transport.close()


def test_serial_stale_input_is_flushed_before_a_query():
    # loop:// echoes what is written: a leftover line must not be taken for the reply.
    port = serial.serial_for_url("loop://", timeout=SHORT_TIMEOUT_S)
    transport = SerialTransport(port, "transducer", SHORT_TIMEOUT_S, "\r", "\r")
    port.write(b"A +9.9999\r")  # a late reply to an earlier poll
    assert transport.query("A") == "A"  # the echo of this command, not the stale line
    transport.close()


def test_serial_reply_bound():
    port = serial.serial_for_url("loop://", timeout=SHORT_TIMEOUT_S)
    transport = SerialTransport(port, "transducer", SHORT_TIMEOUT_S, "", "\r", max_reply_bytes=8)
    with pytest.raises(InstrumentError, match="longer than 8 bytes"):
        transport.query("A" * 20)
    transport.close()


def test_serial_closed_port():
    transport = open_serial("loop://", name="transducer", timeout_s=SHORT_TIMEOUT_S)
    transport.close()
    with pytest.raises(InstrumentError, match="closed"):
        transport.write("A")


def test_serial_bad_url_is_an_instrument_error():
    with pytest.raises(InstrumentError, match="cannot open serial port"):
        open_serial("socket://127.0.0.1:1", name="stage", timeout_s=SHORT_TIMEOUT_S)


def test_address_kinds():
    assert is_serial_address("socket://127.0.0.1:5000") and is_serial_address("/dev/ttyUSB0")
    assert not is_serial_address("TCPIP0::127.0.0.1::5025::SOCKET")
    assert not is_serial_address("USB0::0x0699::0x034A::C000000::INSTR")
    assert isinstance(open_transport("loop://", name="x", timeout_s=SHORT_TIMEOUT_S), SerialTransport)


# -- the scripted transport the driver tests rely on ------------------------------------


def test_scripted_transport_fails_on_a_mismatch_and_on_unused_exchanges():
    from scripted_transport import ScriptedTransport

    transport = ScriptedTransport([("*IDN?", "X,Y,Z,W"), ("*CLS", None)])
    with pytest.raises(AssertionError, match="script expected"):
        transport.query("*RST")
    transport = ScriptedTransport([("*IDN?", "X,Y,Z,W"), ("*CLS", None)])
    assert transport.query("*IDN?") == "X,Y,Z,W"
    with pytest.raises(AssertionError, match="never made"):
        transport.assert_all_used()
    transport.write("*CLS")
    with pytest.raises(AssertionError, match="used up"):
        transport.write("*CLS")
    with pytest.raises(AssertionError, match="no reply scripted"):
        transport.read()


def test_serial_round_trip_over_a_pty_like_a_real_port():
    import os
    import pty
    import tty

    master, slave = pty.openpty()
    tty.setraw(slave)  # a real serial port passes bytes untouched; so must the pty

    def answer_once() -> None:
        request = b""
        while not request.endswith(b"\r"):
            request += os.read(master, 64)
        if request == b"A\r":
            os.write(master, b"A +1.3700 +22.0\r")

    responder = threading.Thread(target=answer_once, daemon=True)
    responder.start()
    transport = open_serial(
        os.ttyname(slave),
        name="transducer",
        baudrate=19200,
        timeout_s=1.0,
        write_termination="\r",
        read_termination="\r",
    )
    try:
        assert transport.query("A") == "A +1.3700 +22.0"
    finally:
        transport.close()
        responder.join(timeout=2)
        os.close(master)
        os.close(slave)


def test_closing_one_visa_session_leaves_the_others_open() -> None:
    # pyvisa shares one ResourceManager per library, and closing it closes every resource
    # it opened: a second session (the watchdog's) must close only itself.
    first = LineServer({"*IDN?": b"FIRST,1,1,1\n"}, b"\n")
    second = LineServer({"*IDN?": b"SECOND,1,1,1\n"}, b"\n")
    try:
        bench_session = open_visa(f"TCPIP0::127.0.0.1::{first.port}::SOCKET", name="meter")
        watchdog_session = open_visa(f"TCPIP0::127.0.0.1::{second.port}::SOCKET", name="watchdog meter")
        assert watchdog_session.query("*IDN?") == "SECOND,1,1,1"
        watchdog_session.close()
        assert bench_session.query("*IDN?") == "FIRST,1,1,1"
        bench_session.close()
    finally:
        first.close()
        second.close()
    third = LineServer({"*IDN?": b"THIRD,1,1,1\n"}, b"\n")
    try:  # with the last session closed, a new one opens afresh
        session = open_visa(f"TCPIP0::127.0.0.1::{third.port}::SOCKET", name="meter")
        assert session.query("*IDN?") == "THIRD,1,1,1"
        session.close()
    finally:
        third.close()


def test_serial_replies_are_split_at_the_terminator_whatever_the_chunks() -> None:
    # read in chunks (not byte by byte): two replies in one chunk, and one in two chunks
    port = serial.serial_for_url("loop://", timeout=SHORT_TIMEOUT_S)
    transport = SerialTransport(port, "stage", SHORT_TIMEOUT_S, "", "\r\n")
    port.write(b"@01 0 OK IDLE -- 0\r\n@01 0 OK IDLE -- 5\r\n@01 0 OK")
    assert transport.read() == "@01 0 OK IDLE -- 0"
    assert transport.read() == "@01 0 OK IDLE -- 5"
    port.write(b" BUSY -- 7\r\n")
    assert transport.read() == "@01 0 OK BUSY -- 7"
    with pytest.raises(InstrumentTimeout):
        transport.read()  # nothing left
    transport.close()


def test_serial_reply_with_a_late_terminator_is_still_bounded() -> None:
    port = serial.serial_for_url("loop://", timeout=SHORT_TIMEOUT_S)
    transport = SerialTransport(port, "transducer", SHORT_TIMEOUT_S, "", "\r", max_reply_bytes=8)
    port.write(b"A +1.37000000\r")  # a terminator, but past the bound
    with pytest.raises(InstrumentError, match="longer than 8 bytes"):
        transport.read()
    transport.close()
