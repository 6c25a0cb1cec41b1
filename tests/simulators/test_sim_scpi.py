"""The SCPI parser and TCP line server, exercised directly and over raw sockets."""

from __future__ import annotations

import math
import socket

import pytest
from hypothesis import given
from hypothesis import strategies as st

from dea_bench.simulators.scpi import (
    ERROR_QUEUE_LENGTH,
    ESR_CME,
    ESR_EXE,
    ScpiDevice,
    ScpiError,
    format_nr3,
    parse_number,
)
from dea_bench.simulators.serial_server import TcpLineServer, split_lines


def make_device() -> tuple[ScpiDevice, dict[str, object]]:
    """A device with one settable, queryable value per channel: `[SOURce#:]VOLTage[:LEVel]:OFFSet`."""
    state: dict[str, object] = {"resets": 0}

    def set_offset(suffixes: list[int], params: list[str]) -> None:
        if len(params) != 1:
            raise ScpiError(-109 if not params else -108)
        state[f"offset{suffixes[0]}"] = parse_number(params[0], minimum=-5.0, maximum=5.0)

    def get_offset(suffixes: list[int], params: list[str]) -> str:
        return format_nr3(float(state.get(f"offset{suffixes[0]}", 0.0)))  # type: ignore[arg-type]

    def reset() -> None:
        state["resets"] = int(state["resets"]) + 1  # type: ignore[call-overload]

    device = ScpiDevice("ACME,SIM,1,1.0", reset=reset)
    device.add("[SOURce#:]VOLTage[:LEVel]:OFFSet", write=set_offset, query=get_offset)
    device.add(
        "[SOURce#:]VOLTage:LIMit:HIGH",
        write=lambda s, p: state.__setitem__("high", p[0]),
        query=lambda s, p: str(state.get("high", "")),
    )
    device.add(
        "[SOURce#:]VOLTage:LIMit:LOW",
        write=lambda s, p: state.__setitem__("low", p[0]),
        query=lambda s, p: str(state.get("low", "")),
    )
    return device, state


def pop_error(device: ScpiDevice) -> int:
    reply = device.handle_line("SYSTem:ERRor?")
    assert reply is not None
    return int(reply.split(",")[0])


@pytest.mark.parametrize(
    "header",
    [
        "SOURce1:VOLTage:LEVel:OFFSet",
        "SOUR1:VOLT:LEV:OFFS",
        "sour1:volt:offs",
        "SOURCE1:VOLTAGE:OFFSET",
        ":VOLT:OFFS",
        "Source:Voltage:Level:Offset",
    ],
)
def test_long_short_any_case_optional_nodes_and_default_suffix(header: str) -> None:
    device, state = make_device()
    assert device.handle_line(f"{header} 1.25") is None
    assert pop_error(device) == 0
    assert state["offset1"] == 1.25
    assert device.handle_line(f"{header}?") == format_nr3(1.25)


def test_suffix_selects_the_channel() -> None:
    device, state = make_device()
    device.handle_line("SOUR2:VOLT:OFFS -2")
    assert state["offset2"] == -2.0 and "offset1" not in state


@pytest.mark.parametrize("header", ["SOURC1:VOLT:OFFS", "SOUR1:VOLTA:OFFS", "SOUR1:OFFS", "VOLT:OFFS:EXTRA", "BOGUS"])
def test_neither_short_nor_long_form_is_undefined_header(header: str) -> None:
    device, _ = make_device()
    device.handle_line(f"{header} 1")
    assert pop_error(device) == -113


def test_semicolons_run_each_unit_and_join_the_replies() -> None:
    device, state = make_device()
    reply = device.handle_line("VOLT:OFFS 1;*IDN?;VOLT:OFFS?")
    assert reply == f"ACME,SIM,1,1.0;{format_nr3(1.0)}"
    assert state["offset1"] == 1.0


def test_a_header_after_a_semicolon_is_relative_to_the_previous_path() -> None:
    device, state = make_device()
    device.handle_line("SOUR1:VOLT:LIM:HIGH 2;LOW -1")
    assert pop_error(device) == 0
    assert (state["high"], state["low"]) == ("2", "-1")


@pytest.mark.parametrize(
    "message, code",
    [
        ("VOLT:OFFS", -109),
        ("VOLT:OFFS 1,2", -108),
        ("VOLT:OFFS 9", -222),
        ("VOLT:OFFS NaN", -224),
        ("VOLT:OFFS abc", -104),
        ("VOLT:OFFS 'open", -102),
        ("*IDN? 1", -108),
        ("*BOGUS", -113),
    ],
)
def test_errors_are_queued_with_the_standard_codes(message: str, code: int) -> None:
    device, state = make_device()
    device.handle_line(message)
    assert pop_error(device) == code
    assert device.handle_line("SYSTem:ERRor?") == '0,"No error"'
    assert "offset1" not in state  # a refused value changes nothing


def test_min_max_infinity() -> None:
    assert parse_number("MIN", minimum=-5, maximum=5) == -5
    assert parse_number("maximum", minimum=-5, maximum=5) == 5
    assert parse_number("INFinity".upper(), minimum=1, maximum=10, infinity=math.inf) == math.inf
    with pytest.raises(ScpiError) as info:
        parse_number("INF", minimum=1, maximum=10)
    assert info.value.code == -224


def test_queue_overflow_replaces_the_last_entry() -> None:
    device, _ = make_device()
    for _ in range(ERROR_QUEUE_LENGTH + 3):
        device.handle_line("BOGUS")
    codes = [pop_error(device) for _ in range(ERROR_QUEUE_LENGTH)]
    assert codes == [-113] * (ERROR_QUEUE_LENGTH - 1) + [-350]
    assert pop_error(device) == 0


def test_common_commands() -> None:
    device, state = make_device()
    assert device.handle_line("*idn?") == "ACME,SIM,1,1.0"
    assert device.handle_line("*OPC?") == "1"
    device.handle_line("*RST")
    assert state["resets"] == 1
    device.handle_line("BOGUS")
    device.handle_line("VOLT:OFFS 99")
    assert int(device.handle_line("*ESR?") or "") == ESR_CME | ESR_EXE
    assert device.handle_line("*ESR?") == "0"  # reading clears it
    device.handle_line("*CLS")
    assert device.errors == []


@pytest.mark.parametrize("value", [50.0, 9.9e37, 1.5, 0.0, -4.995, 123456.789, 1e-3])
def test_nr3_round_trips_and_is_short(value: float) -> None:
    text = format_nr3(value)
    assert float(text) == value
    mantissa = text.split("E")[0]
    assert not mantissa.endswith("00")


def test_split_lines_takes_cr_or_lf() -> None:
    lines, rest = split_lines(b"A\r*IDN?\n\r\nhalf")
    assert lines == ["A", "*IDN?"] and rest == b"half"


def _read_line(sock: socket.socket) -> bytes:
    data = b""
    while not data.endswith(b"\n"):
        chunk = sock.recv(4096)
        assert chunk, "server closed the connection"
        data += chunk
    return data


def test_tcp_server_with_a_raw_socket_client() -> None:
    device, state = make_device()
    server = TcpLineServer(device, name="test").start()
    try:
        with socket.create_connection(("127.0.0.1", server.port), timeout=2) as sock:
            sock.sendall(b"*IDN?\n")
            assert _read_line(sock) == b"ACME,SIM,1,1.0\n"
            sock.sendall(b"VOLT:OF")  # a command split across packets
            sock.sendall(b"FS 2.5\nVOLT:OFFS?\n")
            assert _read_line(sock) == format_nr3(2.5).encode() + b"\n"
            sock.sendall(b"SYST:ERR?\r\n")  # CR LF from a terminal is fine too
            assert _read_line(sock) == b'0,"No error"\n'
    finally:
        server.stop()
        server.stop()  # idempotent
    assert state["offset1"] == 2.5


_SPELLINGS = [("SOURce", True), ("VOLTage", False), ("LEVel", False), ("OFFSet", False)]


@given(
    forms=st.lists(st.booleans(), min_size=4, max_size=4),
    upper=st.lists(st.lists(st.booleans(), min_size=8, max_size=8), min_size=4, max_size=4),
    keep_level=st.booleans(),
    value=st.floats(min_value=-5.0, max_value=5.0, allow_nan=False),
)
def test_any_spelling_of_a_header_reaches_the_same_command(forms, upper, keep_level, value) -> None:
    """Short or long form per node, any letter case, optional node kept or dropped."""
    words = []
    for (word, has_suffix), long_form, cases in zip(_SPELLINGS, forms, upper):
        if word == "LEVel" and not keep_level:
            continue
        text = word if long_form else "".join(ch for ch in word if ch.isupper())
        text = "".join(ch.upper() if up else ch.lower() for ch, up in zip(text, cases + [True] * 8))
        words.append(text + ("2" if has_suffix else ""))
    device, state = make_device()
    device.handle_line(f"{':'.join(words)} {value!r}")
    assert device.errors == []
    assert state["offset2"] == value


def test_units_after_a_failing_one_still_run() -> None:
    device, state = make_device()
    assert device.handle_line("VOLT:OFFS 99;VOLT:OFFS 1;*OPC?") == "1"
    assert state["offset1"] == 1.0 and pop_error(device) == -222


@given(st.text(alphabet=st.sampled_from(list("AB1 ,;:?.-\t")), max_size=40))
def test_the_fast_splits_agree_with_the_full_scan(text: str) -> None:
    """Messages without quotes or parentheses take a str.split shortcut: same units, same parameters."""
    from dea_bench.simulators import scpi

    scanned_units = scpi.split_units(text + '""')  # a quote forces the character scan
    assert scpi.split_units(text) == scanned_units[:-1] + [scanned_units[-1][:-2]]
    scanned = scpi._scan_parameters(text) if text.strip() else []
    try:
        fast = scpi.split_parameters(text)
    except scpi.ScpiError:
        assert any(not p for p in scanned)  # the same empty parameter, refused
    else:
        assert fast == scanned
