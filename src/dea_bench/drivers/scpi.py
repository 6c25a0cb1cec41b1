"""Generic SCPI reply parsing and number formatting, shared by the SCPI drivers.

Each parser raises InstrumentError naming the command and quoting the reply it could
not read.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from dea_bench.core.errors import InstrumentError

_ERROR_REPLY = re.compile(r'^\s*([-+]?\d+)\s*,\s*"(.*)"\s*$')


@dataclass(frozen=True)
class Identity:
    """The four fields of an IEEE 488.2 `*IDN?` reply."""

    manufacturer: str
    model: str
    serial: str
    firmware: str


def parse_float_reply(reply: str, command: str = "") -> float:
    """Parse a numeric SCPI reply ("+1.23450000E+00") into a finite float."""
    try:
        value = float(reply.strip())
    except ValueError:
        raise InstrumentError(f"garbled reply to {command!r}: {reply!r} is not a number") from None
    if not math.isfinite(value):
        raise InstrumentError(f"garbled reply to {command!r}: {reply!r} is not a finite number")
    return value


def parse_bool_reply(reply: str, command: str = "") -> bool:
    """Parse a SCPI boolean reply ("1"/"0", "ON"/"OFF")."""
    text = reply.strip().upper()
    if text in ("1", "ON"):
        return True
    if text in ("0", "OFF"):
        return False
    raise InstrumentError(f"garbled reply to {command!r}: {reply!r} is not 1/0/ON/OFF")


def parse_idn(reply: str, command: str = "*IDN?") -> Identity:
    """Split an `*IDN?` reply "MAKER,MODEL,SERIAL,FIRMWARE" into an Identity."""
    fields = [field.strip() for field in reply.strip().split(",")]
    if len(fields) != 4 or not fields[0] or not fields[1]:
        raise InstrumentError(f"garbled reply to {command!r}: {reply!r} is not 'MANUFACTURER,MODEL,SERIAL,FIRMWARE'")
    return Identity(*fields)


def parse_error_reply(reply: str, command: str = "SYSTem:ERRor?") -> tuple[int, str]:
    """Parse a `SYSTem:ERRor?` reply ('-222,"Data out of range"') into (code, message)."""
    match = _ERROR_REPLY.match(reply)
    if match is None:
        raise InstrumentError(f"garbled reply to {command!r}: {reply!r} is not 'CODE,\"MESSAGE\"'")
    return int(match.group(1)), match.group(2)


def format_number(value: float) -> str:
    """Format a value for a SCPI command: 7 significant digits, plain or exponent form."""
    return f"{value:.7g}"
