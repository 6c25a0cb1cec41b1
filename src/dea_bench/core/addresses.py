"""Placeholder addresses: the example bench file's addresses must be edited before it can run.

An address that still holds the marker `EDIT-ME`, or a `<...>` field such as
`<serial>`, is a placeholder: validation refuses it with one line naming the field, so a
new user who runs the example as it is connects to nothing, instead of to whatever
happens to answer at an address that looks real.

>>> is_placeholder("EDIT-ME: TCPIP0::<ip address>::5025::SOCKET")
True
>>> is_placeholder("TCPIP0::10.0.0.7::5025::SOCKET")
False
"""

from __future__ import annotations

import re

MARKER = "EDIT-ME"
_FIELD = re.compile(r"<[^<>]*>")
# What a real address of each kind looks like, for the error line.
FORMS = {
    "visa": "USB0::0x0699::<product id>::<serial>::INSTR or TCPIP0::<ip address>::5025::SOCKET",
    "serial": "/dev/ttyUSB<n>, COM<n> or socket://<host>:<port>",
}


def is_placeholder(address: str) -> bool:
    """True if `address` still holds the example's marker or a `<...>` field."""
    return MARKER in address.upper() or _FIELD.search(address) is not None


def placeholder_problems(fields: list[tuple[str, str | None]], kinds: dict[str, str]) -> list[str]:
    """One 'field = VALUE: ...' line per placeholder among (field, address) pairs; `kinds`
    maps a field to "visa" or "serial" for the example form shown."""
    problems = []
    for name, address in fields:
        if address and is_placeholder(address):
            form = FORMS.get(kinds.get(name, ""), "")
            hint = f" (the form: {form})" if form else ""
            problems.append(f"{name} = {address!r}: a placeholder: edit this address to your instrument's{hint}")
    return problems
