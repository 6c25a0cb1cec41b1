"""The protocol kinds by name: which kind a file, a protocol object or a run folder is.

A new kind is a package `protocols/<name>/` with a `kind.py` whose `KIND` is a
`ProtocolKind`, and one line in `KINDS`. The kinds are imported only when asked for.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from dea_bench.core.errors import ConfigError
from dea_bench.core.fileio import read_toml
from dea_bench.protocols.common import ProtocolKind

# name: the module whose KIND describes it. "balloon" is the kind of a file without `kind`.
KINDS = {
    "balloon": "dea_bench.protocols.balloon.kind",
    "uniaxial": "dea_bench.protocols.uniaxial.kind",
    "cyclic": "dea_bench.protocols.cyclic.kind",
}
DEFAULT_KIND = "balloon"


def kind_named(name: str) -> ProtocolKind:
    """Return the kind called `name`; KeyError for an unknown name."""
    kind: ProtocolKind = importlib.import_module(KINDS[name]).KIND
    return kind


def declared_kind(path: Path | str) -> str:
    """Return the `kind` a protocol file declares ("balloon" when it has none)."""
    raw = read_toml(Path(path))
    kind = raw.get("kind", DEFAULT_KIND)
    return kind if isinstance(kind, str) else repr(kind)


def kind_of_file(path: Path | str) -> ProtocolKind:
    """Return the kind of a protocol file; ConfigError naming the file, field and value for an unknown one."""
    name = declared_kind(path)
    if name not in KINDS:
        known = ", ".join(f'"{k}"' for k in KINDS)
        raise ConfigError([f"{path}: kind = {name!r}: not a protocol kind; the kinds are {known}"])
    return kind_named(name)


def kind_of_protocol(protocol: Any) -> ProtocolKind:
    """Return the kind whose protocol class `protocol` is; TypeError for anything else."""
    for name in KINDS:
        kind = kind_named(name)
        if isinstance(protocol, kind.protocol_type):
            return kind
    raise TypeError(f"not a protocol of any kind: {type(protocol).__name__}")


def kind_of_run(run_dir: Path | str) -> ProtocolKind:
    """Return the kind a run folder's record holds (the default kind when none says otherwise)."""
    for name in KINDS:
        kind = kind_named(name)
        if name != DEFAULT_KIND and kind.is_run(Path(run_dir)):
            return kind
    return kind_named(DEFAULT_KIND)


def load_any(protocol: Any) -> tuple[ProtocolKind, Any]:
    """Return (kind, protocol) for a protocol object or a path to a protocol file (validated)."""
    if isinstance(protocol, (str, Path)):
        kind = kind_of_file(protocol)
        return kind, kind.load(Path(protocol))
    return kind_of_protocol(protocol), protocol
