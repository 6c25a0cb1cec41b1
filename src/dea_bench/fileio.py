"""Load TOML files into pydantic models, with every problem named by file, field and value.

Also the one atomic text write (synced temporary file, rename, synced folder).
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from dea_bench.errors import ConfigError
from dea_bench.units import FILE_CONTEXT

ModelT = TypeVar("ModelT", bound=BaseModel)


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


def read_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file; raise ConfigError naming the file on a missing file or bad syntax."""
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def validation_problems(path: Path | str, error: ValidationError) -> list[str]:
    """Turn a pydantic ValidationError into lines 'FILE: field.path = VALUE: message'."""
    problems = []
    for item in error.errors():
        field = ".".join(str(part) for part in item["loc"]) or "(top level)"
        message = item["msg"].removeprefix("Value error, ")
        if item["type"] == "missing":
            problems.append(f"{path}: {field}: required field is missing")
        elif item["type"] == "extra_forbidden":
            problems.append(f"{path}: {field}: unknown field (value {item.get('input')!r})")
        else:
            problems.append(f"{path}: {field} = {item.get('input')!r}: {message}")
    return problems


def load_model(path: Path | str, model: type[ModelT], data: dict[str, Any] | None = None) -> ModelT:
    """Validate TOML `path` (or already-read `data`) as `model`; ConfigError lists every problem."""
    path = Path(path)
    raw = read_toml(path) if data is None else data
    try:
        # A file must write its units (`FILE_CONTEXT`); Python callers pass SI floats.
        return model.model_validate(raw, context=FILE_CONTEXT)
    except ValidationError as exc:
        raise ConfigError(validation_problems(path, exc)) from None
