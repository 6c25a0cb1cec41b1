"""Load TOML files into pydantic models, with every problem named by file, field and value.

Also the one atomic text write (synced temporary file, rename, synced folder).
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

from dea_bench.core.errors import ConfigError
from dea_bench.core.units import FILE_CONTEXT

ModelT = TypeVar("ModelT", bound=BaseModel)

# Every table of a protocol, bench or material file: unknown fields are errors, values
# are immutable once loaded, and types are strict (a TOML `true` is not the number 1,
# nor the text "3" an integer; an integer is still accepted where a float is asked).
FILE_MODEL_CONFIG = ConfigDict(extra="forbid", frozen=True, strict=True)


def write_text_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` through a synced temporary file and a rename."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _fsync_dir(folder: Path) -> None:
    """Sync a directory so a rename in it survives a crash (POSIX only)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# A protocol or bench file is a few kB; anything far larger is not one (and would be read whole).
MAX_FILE_BYTES = 10_000_000


def read_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file; raise ConfigError naming the file for anything that is not one.

    Missing, a folder, unreadable, not UTF-8 (a binary file), too large, bad TOML
    syntax, or nested too deep to parse: each is one line naming the file.
    """
    shown = repr(str(path)) if "\x00" in str(path) else str(path)
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(f"{shown}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{shown}: is a folder, not a TOML file") from None
    except PermissionError:
        raise ConfigError(f"{shown}: permission denied") from None
    except ValueError as exc:  # a NUL byte in the path
        raise ConfigError(f"{shown}: not a usable path ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{shown}: cannot be read ({exc.strerror or exc})") from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f"{shown}: larger than {MAX_FILE_BYTES // 1_000_000} MB: not a protocol or bench file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{shown}: not a UTF-8 text file (byte {exc.start}: {data[exc.start : exc.start + 1]!r})"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{shown}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{shown}: not valid TOML: nested too deep to read") from None


def validation_problems(path: Path | str, error: ValidationError) -> list[str]:
    """Turn a pydantic ValidationError into lines 'FILE: field.path = VALUE: message'."""
    problems = []
    for item in error.errors():
        field = ".".join(str(part) for part in item["loc"]) or "(top level)"
        message = item["msg"].removeprefix("Value error, ")
        value = _shown(item.get("input"))
        if item["type"] == "missing":
            problems.append(f"{path}: {field}: required field is missing")
        elif item["type"] == "extra_forbidden":
            problems.append(f"{path}: {field}: unknown field (value {value})")
        else:
            problems.append(f"{path}: {field} = {value}: {message}")
    return problems


def _shown(value: Any, limit: int = 80) -> str:
    """The value as the file holds it, cut to `limit` characters (a mutated file can hold megabytes)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def load_model(path: Path | str, model: type[ModelT], data: dict[str, Any] | None = None) -> ModelT:
    """Validate TOML `path` (or already-read `data`) as `model`; ConfigError lists every problem."""
    path = Path(path)
    raw = read_toml(path) if data is None else data
    try:
        # A file must write its units (`FILE_CONTEXT`); Python callers pass SI floats.
        return model.model_validate(raw, context=FILE_CONTEXT)
    except ValidationError as exc:
        raise ConfigError(validation_problems(path, exc)) from None
