"""What the report says about the run's scale: where the dome's footprint, the scale's measure
(2 x the pipe radius across it), moved beyond its uncertainty during the run (the
`footprint_changed` warnings, vision/tracking.py)."""

from __future__ import annotations

import math
from typing import Any

from dea_bench.protocols.balloon.rundata import RunData


def footprint_lines(data: RunData) -> list[str]:
    """Return the summary's line on the footprint's changes (none: no line)."""
    changes = [e for e in data.events if e.get("kind") == "footprint_changed"]
    if not changes:
        return []
    parts = [_change_text(e) for e in changes[:4]] + (["..."] if len(changes) > 4 else [])
    times = "once" if len(changes) == 1 else f"{len(changes)} times"
    return [
        f"scale: the dome's footprint changed {times} ({'; '.join(parts)}): the camera moved or was refocused, "
        "or the rim was found elsewhere; the apexes before and after are on different scales (warned "
        "footprint_changed in events.jsonl)"
    ]


def _change_text(event: dict[str, Any]) -> str:
    before, now = _number(event.get("footprint_before_px")), _number(event.get("footprint_px"))
    sigmas = _number(event.get("sigmas"))
    if before is None or now is None:
        return f"step {event.get('step', '?')}"
    shown = f" ({sigmas:+.1f} sigma)" if sigmas is not None else ""
    return f"step {event.get('step', '?')}: {before:.1f} -> {now:.1f} px{shown}"


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None
