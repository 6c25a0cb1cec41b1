"""Typed terminal events for scipy's `solve_ivp` and model/dop853.py, which read `terminal` and `direction`
off the function."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, cast

import numpy as np


class TerminalEvent(Protocol):
    """An event function g(t, y) that stops the integration where it crosses zero."""

    terminal: bool
    direction: float

    def __call__(self, t: float, y: Any, /) -> float:
        """The event's value at the state y: an array from solve_ivp, a list of floats from model/dop853.py."""
        ...


def terminal_event(condition: Callable[[float, np.ndarray], float], direction: float = 0.0) -> TerminalEvent:
    """Mark `condition` as terminal, crossing zero in `direction` (-1 falling, +1 rising, 0 either).

    The attributes are set on the function itself (no wrapper: events run at every step).
    """
    event = cast(TerminalEvent, condition)
    event.terminal = True
    event.direction = direction
    return event
