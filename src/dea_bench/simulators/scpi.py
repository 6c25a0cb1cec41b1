"""A small IEEE 488.2 / SCPI command parser for the simulated instruments.

`ScpiDevice` takes one message line (`;`-separated program units), matches each header
against its registered command patterns and keeps the standard error queue and event
status register. Patterns are written as in manuals: `[SOURce#:]VOLTage[:LEVel]:OFFSet`,
upper case = the short form, `[...]` = an optional node, `#` = a numeric suffix
(default 1). A header matches the short or the long form in any case, nothing between
(`SOUR`, `source`, not `SOURC`). Serve it with `serial_server.TcpLineServer`.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

ERROR_MESSAGES: dict[int, str] = {
    0: "No error",
    -100: "Command error",
    -102: "Syntax error",
    -104: "Data type error",
    -108: "Parameter not allowed",
    -109: "Missing parameter",
    -113: "Undefined header",
    -114: "Header suffix out of range",
    -200: "Execution error",
    -220: "Parameter error",
    -221: "Settings conflict",
    -222: "Data out of range",
    -224: "Illegal parameter value",
    -350: "Queue overflow",
}
ERROR_QUEUE_LENGTH = 10

# Event status register bits (IEEE 488.2): which error class sets which bit; PON at power-up.
ESR_OPC, ESR_QYE, ESR_DDE, ESR_EXE, ESR_CME, ESR_PON = 0x01, 0x04, 0x08, 0x10, 0x20, 0x80
# Status byte bits: error/event queue not empty, message available, event status, master summary.
STB_EAV, STB_MAV, STB_ESB, STB_MSS = 0x04, 0x10, 0x20, 0x40


class ScpiError(Exception):
    """A command failed with a standard SCPI error code; the message adds detail."""

    def __init__(self, code: int, detail: str = "") -> None:
        self.code = code
        self.detail = detail
        super().__init__(f"{code},{ERROR_MESSAGES.get(code, 'Error')}: {detail}")


@dataclass(frozen=True)
class _Node:
    long: str  # upper-cased long form
    short: str  # upper-cased short form
    optional: bool
    has_suffix: bool


def _parse_pattern(pattern: str) -> tuple[_Node, ...]:
    """Turn `[SOURce#:]VOLTage[:LEVel]:OFFSet` into nodes."""
    nodes = []
    for match in re.finditer(r"(\[)?:?([A-Za-z]+)(#)?:?(\])?", pattern):
        word = match.group(2)
        short = "".join(ch for ch in word if ch.isupper() or ch.isdigit()) or word
        nodes.append(_Node(word.upper(), short.upper(), match.group(1) is not None, match.group(3) is not None))
    return tuple(nodes)


Handler = Callable[[list[int], list[str]], "str | None"]
# A parsed message unit: (its handler, or the upper-cased header of a common command; the
# numeric suffixes, None for a common command; the parameters; the path after it).
_Parsed = tuple["Handler | str", "tuple[int, ...] | None", tuple[str, ...], tuple[str, ...]]


@dataclass
class _Command:
    pattern: str
    nodes: tuple[_Node, ...]
    write: Handler | None
    query: Handler | None


_TOKEN = re.compile(r"^([A-Za-z][A-Za-z_]*?)(\d*)$")


def _match(nodes: Sequence[_Node], tokens: Sequence[str]) -> list[int] | None:
    """Match header tokens to pattern nodes (optional nodes may be skipped); return suffixes."""
    if not nodes:
        return [] if not tokens else None
    node, rest = nodes[0], nodes[1:]
    if tokens:
        parsed = _TOKEN.match(tokens[0])
        if parsed is not None:
            word, digits = parsed.group(1).upper(), parsed.group(2)
            if word in (node.long, node.short) and (node.has_suffix or not digits):
                tail = _match(rest, tokens[1:])
                if tail is not None:
                    suffix = int(digits) if digits else 1
                    return ([suffix] if node.has_suffix else []) + tail
    if node.optional:
        tail = _match(rest, tokens)
        if tail is not None:
            return ([1] if node.has_suffix else []) + tail
    return None


def split_units(message: str) -> list[str]:
    """Split a message at `;` outside quoted strings."""
    if '"' not in message and "'" not in message:
        return message.split(";")  # the common case, ~20x faster than the scan below
    units, current, quote = [], [], ""
    for ch in message:
        if quote:
            current.append(ch)
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
            current.append(ch)
        elif ch == ";":
            units.append("".join(current))
            current = []
        else:
            current.append(ch)
    if quote:
        raise ScpiError(-102, "unterminated string")
    units.append("".join(current))
    return units


def split_parameters(text: str) -> list[str]:
    """Split the parameter text at commas outside quotes and parentheses."""
    if not text.strip():
        return []
    if not any(c in text for c in "\"'()"):
        params = [p.strip() for p in text.split(",")]  # the common case: nothing nests
    else:
        params = _scan_parameters(text)
    if any(not p for p in params):
        raise ScpiError(-102, f"empty parameter in {text!r}")
    return params


def _scan_parameters(text: str) -> list[str]:
    params: list[str] = []
    current: list[str] = []
    depth, quote = 0, ""
    for ch in text:
        if quote:
            current.append(ch)
            if ch == quote:
                quote = ""
            continue
        if ch in "\"'":
            quote = ch
        elif ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif ch == "," and depth == 0:
            params.append("".join(current).strip())
            current = []
            continue
        current.append(ch)
    params.append("".join(current).strip())
    return params


_NUMBER = re.compile(r"^([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-z]*)$")


def split_number_unit(text: str) -> tuple[float, str]:
    """Split `1.5VPP` or `-3 dBm` into (1.5, "VPP"); -104 if it is not a number, -224 if not finite."""
    match = _NUMBER.match(text.strip())
    if match is None:
        raise ScpiError(-104, f"{text!r} is not a number")
    value = float(match.group(1))
    if not math.isfinite(value):
        raise ScpiError(-224, f"{text!r} is not finite")
    return value, match.group(2).upper()


def parse_choice(text: str, choices: Sequence[str]) -> str:
    """Match a character parameter against words written as in manuals (`NORMal`, `INVerted`);
    return the short form in upper case (`NORM`), or raise -224."""
    word = text.strip().upper()
    for choice in choices:
        short = "".join(ch for ch in choice if ch.isupper() or ch.isdigit()) or choice.upper()
        if word in (choice.upper(), short.upper()):
            return short.upper()
    raise ScpiError(-224, f"{text!r} is not one of {', '.join(choices)}")


def parse_number(
    text: str,
    *,
    minimum: float,
    maximum: float,
    infinity: float | None = None,
    units: dict[str, float] | None = None,
) -> float:
    """Parse a numeric parameter: a number (optionally with a unit suffix), MINimum, MAXimum,
    or INFinity where `infinity` gives its value. Refuse NaN (-224), other words (-104),
    and values outside [minimum, maximum] (-222)."""
    word = text.strip().upper()
    if word in ("MIN", "MINIMUM"):
        return minimum
    if word in ("MAX", "MAXIMUM"):
        return maximum
    if word in ("INF", "INFINITY", "+INF", "+INFINITY"):
        if infinity is None:
            raise ScpiError(-224, f"{text!r} not allowed here")
        return infinity
    if word in ("NAN", "-INF", "NINF", "-INFINITY") or word == "9.91E+37" or word == "9.91E37":
        raise ScpiError(-224, f"{text!r} is not a usable value")
    match = _NUMBER.match(text.strip())
    if match is None:
        raise ScpiError(-104, f"{text!r} is not a number")
    value = float(match.group(1))
    suffix = match.group(2).upper()
    if suffix:
        scale = (units or {}).get(suffix)
        if scale is None:
            raise ScpiError(-104, f"unit {match.group(2)!r} not accepted in {text!r}")
        value *= scale
    if not math.isfinite(value):
        raise ScpiError(-224, f"{text!r} is not finite")
    if not (minimum <= value <= maximum):
        raise ScpiError(-222, f"{text!r} outside [{minimum:g}, {maximum:g}]")
    return value


def parse_bool(text: str) -> bool:
    """Parse ON|OFF|1|0 (any case)."""
    word = text.strip().upper()
    if word in ("ON", "1"):
        return True
    if word in ("OFF", "0"):
        return False
    raise ScpiError(-224, f"{text!r} is not ON, OFF, 1 or 0")


def format_nr2(value: float) -> str:
    """Format a plain decimal reply as the AFG3000 does for percentages, e.g. 50.0, 99.999."""
    return repr(float(round(value, 9)))


def format_nr3(value: float) -> str:
    """Format like the AFG3000's replies: shortest mantissa, e.g. 5.0E+1, 9.9E+37, 1.5E+0."""
    mantissa, exponent = f"{value:.12E}".split("E")
    mantissa = mantissa.rstrip("0")
    if mantissa.endswith("."):
        mantissa += "0"
    return f"{mantissa}E{int(exponent):+d}"


def expect_count(params: list[str], count: int) -> None:
    """Raise -109 for missing and -108 for extra parameters."""
    if len(params) < count:
        raise ScpiError(-109, f"expected {count} parameter(s), got {len(params)}")
    if len(params) > count:
        raise ScpiError(-108, f"expected {count} parameter(s), got {len(params)}: {params!r}")


@dataclass
class ScpiDevice:
    """Parses SCPI messages and keeps the 488.2 status: subclass or `add` commands to it.

    `identity` is the *IDN? reply; `reset` is called on *RST, `trigger` on *TRG; `options`
    is the *OPT? reply; `power_on_esr` the event status register at power-up (PON).
    """

    identity: str
    reset: Callable[[], None] = lambda: None
    trigger: Callable[[], None] | None = None
    options: str = "0"
    power_on_esr: int = 0
    _commands: list[_Command] = field(default_factory=list)
    _errors: list[tuple[int, str]] = field(default_factory=list)
    _esr: int = 0
    _resolved: dict[tuple[str, ...], tuple[_Command, tuple[int, ...]] | None] = field(default_factory=dict)
    _parsed: dict[tuple[str, tuple[str, ...]], _Parsed] = field(default_factory=dict)
    _ese: int = 0
    _sre: int = 0
    _psc: bool = True

    def __post_init__(self) -> None:
        self._esr = self.power_on_esr
        self.add("SYSTem:ERRor[:NEXT]", query=self._query_error)
        self.add("SYSTem:ERRor:COUNt", query=lambda s, p: str(len(self._errors)))

    def add(self, pattern: str, *, write: Handler | None = None, query: Handler | None = None) -> None:
        """Register a command pattern with a set handler and/or a query handler."""
        self._commands.append(_Command(pattern, _parse_pattern(pattern), write, query))
        self._resolved.clear()
        self._parsed.clear()

    # ---- the error queue -------------------------------------------------------------
    def push_error(self, code: int, detail: str = "") -> None:
        """Queue an error; on overflow the last entry becomes -350 (IEEE 488.2)."""
        if code <= -100:
            self._esr |= ESR_CME if code > -200 else ESR_EXE if code > -300 else ESR_DDE
        if len(self._errors) >= ERROR_QUEUE_LENGTH:
            self._errors[-1] = (-350, ERROR_MESSAGES[-350])
            return
        message = ERROR_MESSAGES.get(code, "Error")
        self._errors.append((code, f"{message}; {detail}" if detail else message))

    def _query_error(self, suffixes: list[int], params: list[str]) -> str:
        expect_count(params, 0)
        code, message = self._errors.pop(0) if self._errors else (0, ERROR_MESSAGES[0])
        return f'{code},"{message}"'

    @property
    def errors(self) -> list[tuple[int, str]]:
        """Return a copy of the error queue (oldest first)."""
        return list(self._errors)

    # ---- message handling ------------------------------------------------------------
    def handle_line(self, line: str) -> str | None:
        """Execute one message; return the replies joined by `;`, or None if no query."""
        parsed = self._parsed.get((line, ()))
        if parsed is not None:  # a one-unit message parsed before (the watchdog's scan): run it
            try:
                return self._run(parsed, [])[0]
            except ScpiError as exc:
                self.push_error(exc.code, exc.detail)
                return None
        replies: list[str] = []
        try:
            units = split_units(line.strip())
        except ScpiError as exc:
            self.push_error(exc.code, exc.detail)
            return None
        previous_path: list[str] = []
        for unit in units:
            unit = unit.strip()
            if not unit:
                continue
            try:
                reply, previous_path = self._execute(unit, previous_path)
            except ScpiError as exc:
                # Queue it and go on with the next unit, so that a trailing *OPC? or query
                # still answers (as most instruments do) and the client does not hang.
                self.push_error(exc.code, exc.detail)
                continue
            if reply is not None:
                replies.append(reply)
        return ";".join(replies) if replies else None

    def is_one_unit(self, line: str) -> bool:
        """True when `line` has been parsed as one whole message unit (no `;`, no path before it)."""
        return (line, ()) in self._parsed

    def _execute(self, unit: str, previous_path: list[str]) -> tuple[str | None, list[str]]:
        # A message unit's parse depends only on its text and the path before it; remembered
        # (a client sends the same few units thousands of times: the watchdog's scan at 200 Hz).
        key = (unit, tuple(previous_path))
        parsed = self._parsed.get(key)
        if parsed is None:
            parsed = self._parse(unit, previous_path)
            if len(self._parsed) < 4096:  # a fuzzing client cannot grow it without bound
                self._parsed[key] = parsed
        return self._run(parsed, previous_path)

    def _run(self, parsed: _Parsed, previous_path: list[str]) -> tuple[str | None, list[str]]:
        """Call a parsed unit's handler; return its reply and the path after it."""
        handler, suffixes, params, path = parsed
        if suffixes is None:  # a common command: handler is the upper-cased header
            return self._common(str(handler), list(params)), previous_path
        assert callable(handler)
        return handler(list(suffixes), list(params)), list(path)

    def _parse(self, unit: str, previous_path: list[str]) -> _Parsed:
        """Return (handler, suffixes, params, path after it) for one message unit; raise ScpiError."""
        header, _, rest = unit.partition(" ")
        header = header.strip()
        if "\t" in header:
            header, _, more = header.partition("\t")
            rest = more + " " + rest
        params = tuple(split_parameters(rest))
        if header.startswith("*"):
            return header.upper(), None, params, tuple(previous_path)
        is_query = header.endswith("?")
        name = header[:-1] if is_query else header
        absolute = name.startswith(":")
        tokens = [t for t in name.lstrip(":").split(":")]
        if not all(tokens):
            raise ScpiError(-102, f"bad header {header!r}")
        # After `;` a header is relative to the previous command's path (SCPI 6.2.4);
        # fall back to the root, as most instruments do.
        candidates = [tokens] if absolute or not previous_path else [previous_path + tokens, tokens]
        for candidate in candidates:
            found = self._resolve(tuple(candidate))
            if found is None:
                continue
            command, suffixes = found
            handler = command.query if is_query else command.write
            if handler is None:
                raise ScpiError(-113, f"{header!r} has no {'query' if is_query else 'set'} form")
            return handler, suffixes, params, tuple(candidate[:-1])
        raise ScpiError(-113, repr(header))

    def _resolve(self, tokens: tuple[str, ...]) -> tuple[_Command, tuple[int, ...]] | None:
        """The command a header's nodes name, and its numeric suffixes; remembered per spelling
        (a client asks the same few headers thousands of times: the watchdog's scan at 200 Hz)."""
        cache = self._resolved
        if tokens in cache:
            return cache[tokens]
        found = None
        for command in self._commands:
            suffixes = _match(command.nodes, list(tokens))
            if suffixes is not None:
                found = (command, tuple(suffixes))
                break
        if len(cache) < 4096:  # a fuzzing client cannot grow it without bound
            cache[tokens] = found
        return found

    def status_byte(self) -> int:
        """Return the IEEE 488.2 status byte: EAV, ESB and the master summary MSS."""
        stb = STB_EAV if self._errors else 0
        if self._esr & self._ese:
            stb |= STB_ESB
        if stb & self._sre & ~STB_MSS:
            stb |= STB_MSS
        return stb

    def _common(self, header: str, params: list[str]) -> str | None:
        """The IEEE 488.2 common commands (`*IDN?`, `*RST`, the status system...)."""
        queries: dict[str, Callable[[], str]] = {
            "*IDN?": lambda: self.identity,
            "*OPC?": lambda: "1",  # every operation here completes before the reply
            "*ESR?": self._read_esr,
            "*ESE?": lambda: str(self._ese),
            "*SRE?": lambda: str(self._sre),
            "*STB?": lambda: str(self.status_byte()),
            "*OPT?": lambda: self.options,
            "*TST?": lambda: "0",  # self test passed
            "*CAL?": lambda: "0",  # calibration passed
            "*PSC?": lambda: "1" if self._psc else "0",
        }
        if header in queries:
            expect_count(params, 0)
            return queries[header]()
        if header in ("*ESE", "*SRE", "*PSC"):
            expect_count(params, 1)
            if header == "*PSC":
                self._psc = parse_bool(params[0])
                return None
            value = round(parse_number(params[0], minimum=0, maximum=255))
            if header == "*ESE":
                self._ese = value
            else:
                self._sre = value & ~STB_MSS  # bit 6 cannot be enabled (488.2)
            return None
        actions: dict[str, Callable[[], None]] = {
            "*RST": self.reset,
            "*CLS": self._clear_status,
            "*OPC": self._set_opc,
            "*WAI": lambda: None,  # nothing is ever pending
        }
        if self.trigger is not None:
            actions["*TRG"] = self.trigger
        if header in actions:
            expect_count(params, 0)
            actions[header]()
            return None
        raise ScpiError(-113, repr(header))

    def _read_esr(self) -> str:
        value, self._esr = self._esr, 0
        return str(value)

    def _clear_status(self) -> None:
        self._errors.clear()
        self._esr = 0

    def _set_opc(self) -> None:
        self._esr |= ESR_OPC


_CHANNEL_LIST = re.compile(r"^\(\s*@\s*([0-9,:\s]+)\)$")


def parse_channel_list(text: str, channel_range: tuple[int, int]) -> list[int]:
    """Parse a SCPI channel list `(@101)`, `(@101,102)` or `(@101:103)` within `channel_range`.

    -224 for a malformed list (a channel number of more than 6 digits included: no card
    has one, and Python refuses int() of 4300 digits), -222 for one outside the range.
    Remembered per text: a scanning client sends the same list at every sample.
    """
    return list(_channel_list(text, channel_range))


@functools.lru_cache(maxsize=256)
def _channel_list(text: str, channel_range: tuple[int, int]) -> tuple[int, ...]:
    """Parse a SCPI channel list `(@101)`, `(@101,102)` or `(@101:103)` within `channel_range`.

    -224 for a malformed list (a channel number of more than 6 digits included: no card
    has one, and Python refuses int() of 4300 digits), -222 for one outside the range.
    """
    match = _CHANNEL_LIST.match(text.strip())
    if match is None:
        raise ScpiError(-224, f"{text[:40]!r} is not a channel list like (@{channel_range[0]})")
    channels: list[int] = []
    for part in match.group(1).split(","):
        first, _, last = (piece.strip() for piece in part.partition(":"))
        if not (first.isdigit() and len(first) <= 6) or (last and not (last.isdigit() and len(last) <= 6)):
            raise ScpiError(-224, f"bad channel {part.strip()[:20]!r}")
        low, high = int(first), int(last) if last else int(first)
        if not (channel_range[0] <= low <= high <= channel_range[1]):
            raise ScpiError(-222, f"channel {part.strip()} outside {channel_range}")
        channels.extend(range(low, high + 1))
    return tuple(channels)
