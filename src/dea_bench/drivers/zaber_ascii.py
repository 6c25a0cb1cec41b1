"""Zaber ASCII message framing: the parts of a command or reply line, message IDs, checksums.

A command is `/[device] [axis] [message id] [command words] [:CC]`; a reply is
`@DD A [ID] OK|RJ BUSY|IDLE FLAG DATA[:CC]`, an info message `#DD A [ID] TEXT[:CC]`, an
alert `!DD A STATUS FLAG [DATA][:CC]`. The checksum CC is the LRC of the bytes between the
leading `/`, `@`, `#` or `!` and the `:`: their sum modulo 256, negated, as two hex digits,
so that the bytes and the checksum add up to 0 modulo 256. Pure functions only: the driver
and the simulated stage both frame with them.

>>> lrc("1 0 00 get pos")
'2D'
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_CHECKSUM = re.compile(r"^(.*):([0-9A-Fa-f]{2})$")


def lrc(body: str) -> str:
    """Return the Zaber checksum of `body` (the text after the first character), 2 hex digits."""
    return f"{(-sum(body.encode('ascii'))) & 0xFF:02X}"


def split_checksum(text: str) -> tuple[str, bool | None]:
    """Split a trailing `:CC` off a line; return (line without it, checksum ok or None if absent)."""
    match = _CHECKSUM.match(text)
    if match is None:
        return text, None
    line, given = match.group(1), match.group(2).upper()
    return line, len(line) > 0 and lrc(line[1:]) == given


def with_checksum(line: str) -> str:
    """Append `:CC` for `line` (which starts with its `/`, `@`, `#` or `!`)."""
    return f"{line}:{lrc(line[1:])}"


@dataclass(frozen=True)
class Command:
    """A parsed command line. `device` or `axis` None: not given (all devices, axis 0)."""

    device: int | None
    axis: int | None
    message_id: int | None
    words: tuple[str, ...]
    checksummed: bool


def parse_command(line: str) -> Command | None:
    """Parse one command line; None if it is no command or its checksum is wrong (a device
    discards a corrupted message, so the host sees no reply)."""
    text = line.strip()
    if not text.startswith("/"):
        return None
    text, checksum_ok = split_checksum(text)
    if checksum_ok is False:
        return None
    tokens = text[1:].split()
    numbers: list[int] = []
    # Device (0-99), axis (0-9) and message ID (0-99) are short: a longer number is no address.
    while tokens and tokens[0].isdigit() and len(tokens[0]) <= 3 and len(numbers) < 3:
        numbers.append(int(tokens.pop(0)))
    device = numbers[0] if numbers else None
    axis = numbers[1] if len(numbers) > 1 else None
    message_id = numbers[2] if len(numbers) > 2 else None
    return Command(device, axis, message_id, tuple(w.lower() for w in tokens), checksum_ok is True)


def reply_prefix(kind: str, device: int, axis: int, message_id: int | None) -> str:
    """Return `@01 0` or `@01 0 12` (with the message ID echoed, two digits)."""
    head = f"{kind}{device:02d} {axis}"
    return head if message_id is None else f"{head} {message_id:02d}"
