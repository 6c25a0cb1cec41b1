"""Load TOML files into pydantic models, with every problem named by file, field and value.

Also the one atomic text write (synced temporary file, rename, synced folder).
"""

from __future__ import annotations

import difflib
import os
import re
import stat
import tomllib
import typing
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError
from pydantic.fields import FieldInfo

from dea_bench.core.errors import ConfigError
from dea_bench.core.pathnames import path_problem, shown_path
from dea_bench.core.units import FILE_CONTEXT, SIUnit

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


class FileUnusable(ConfigError):
    """A file that cannot be read as a TOML file at all: `reason` says why, without the path."""

    def __init__(self, path: Path | str, reason: str) -> None:
        self.reason = reason
        super().__init__(f"{shown_path(path)}: {reason}")


def read_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file; raise FileUnusable (a ConfigError) naming the file for anything that is not one.

    Missing, a folder, a FIFO, device or socket (never opened: a FIFO would block), a
    path with a NUL byte or too long, unreadable, not UTF-8 (a binary file), too large,
    bad TOML syntax, nested too deep to parse, or tables and lists nested more than
    MAX_NESTING deep (a dotted key of 20,000 parts): each is one line naming the file.
    """
    try:
        kind = os.stat(path).st_mode
        if stat.S_ISDIR(kind):
            raise FileUnusable(path, "is a folder, not a TOML file")
        if not stat.S_ISREG(kind):
            raise FileUnusable(path, f"is {_special(kind)}, not a regular file: not read")
        # O_NONBLOCK: should the path become a FIFO after the check, opening it does not wait for a writer.
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
        with os.fdopen(descriptor, "rb") as handle:
            if not stat.S_ISREG(os.fstat(handle.fileno()).st_mode):
                raise FileUnusable(path, "is not a regular file: not read")
            data = handle.read(MAX_FILE_BYTES + 1)
    except (OSError, ValueError) as exc:
        raise FileUnusable(path, path_problem(exc)) from None
    if len(data) > MAX_FILE_BYTES:
        raise FileUnusable(path, f"larger than {MAX_FILE_BYTES // 1_000_000} MB: not a protocol or bench file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileUnusable(
            path, f"not a UTF-8 text file (byte {exc.start}: {data[exc.start : exc.start + 1]!r})"
        ) from None
    long_key = _long_dotted_key(text)
    if long_key is not None:  # tomllib would take seconds to read it, and the check below refuse it
        raise FileUnusable(path, f"{long_key}: {_TOO_NESTED}")
    try:
        parsed = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FileUnusable(path, f"not valid TOML: {exc}") from None
    except RecursionError:
        raise FileUnusable(path, f"not valid TOML: {_too_deep(text)} nested too deep to read") from None
    deep = _nested_too_deep(parsed)
    if deep is not None:
        raise FileUnusable(path, f"{_key_path(deep[:3])}...: {_TOO_NESTED}")
    return parsed


# Tables and lists inside one another beyond which a file is no dea-bench file: the deepest a
# protocol or bench file goes is 3 or 4 (a list of tables of lists). tomllib reads a dotted
# key of any length (`a.a.a....a = 1`, 20,000 parts) without recursing, and every reader after
# it (pydantic, str(), json.dumps of the [metadata] kept in run.json) would recurse on it.
MAX_NESTING = 32
_TOO_NESTED = (
    f"more than {MAX_NESTING} tables or lists inside one another: no protocol, bench or material file nests so deep"
)
# A bare key, dotted or not, before a line's `=` or in a table's header.
_BARE_KEY = re.compile(r"^\s*([A-Za-z0-9_\-. \t]+)=")
_BARE_HEADER = re.compile(r"^\s*\[\[?([A-Za-z0-9_\-. \t]+)\]\]?\s*(#.*)?$")


def _long_dotted_key(text: str) -> str | None:
    """ "TABLE.a.b... (line N)" (its first three parts) for the first bare key of more than
    MAX_NESTING + 1 parts, or None.

    tomllib's time grows as the square of a dotted key's parts (20,000 parts: 6 s); such a
    key nests tables deeper than MAX_NESTING, so the file is refused before it is read. Only
    bare keys outside multi-line strings are counted (a quoted part may hold a dot).
    """
    table: list[str] = []
    in_string = ""
    for number, line in enumerate(text.splitlines(), start=1):
        for quote in ('"""', "'''"):
            if (not in_string or in_string == quote) and line.count(quote) % 2:
                in_string = "" if in_string else quote
        if in_string:
            continue
        header = _BARE_HEADER.match(line)
        match = header or _BARE_KEY.match(line)
        if match is None:
            continue
        parts = [part.strip() for part in match.group(1).split(".")]
        if len(parts) > MAX_NESTING + 1:
            whole = parts if header else [*table, *parts]  # a header names its table from the top
            return f"{_bounded('.'.join(whole[:3]))}... (line {number})"
        if header:
            table = parts
    return None


def _nested_too_deep(data: dict[str, Any]) -> tuple[Any, ...] | None:
    """The keys to the first table or list nested more than MAX_NESTING deep, or None (no recursion)."""
    stack: list[tuple[tuple[Any, ...], Any]] = [((), data)]
    while stack:
        keys, value = stack.pop()
        if len(keys) > MAX_NESTING:
            return keys
        items = value.items() if isinstance(value, dict) else enumerate(value)
        stack.extend(((*keys, key), item) for key, item in items if isinstance(item, (dict, list)))
    return None


def _key_path(keys: tuple[Any, ...]) -> str:
    """`metadata.a.b[0]`, as a message shows a key (bounded)."""
    return _bounded("".join(f"[{key}]" if isinstance(key, int) else f".{key}" for key in keys).lstrip("."))


# Brackets or braces open at once beyond which a line is the one that nested too deep.
_DEEP = 100
_TABLE_HEADER = re.compile(r"^\s*\[\[?([^\[\]=]+)\]\]?\s*(#.*)?$")


def _too_deep(text: str) -> str:
    """Where a file nests too deep for the TOML reader: "KEY (line N)", or "a value" when no line shows it."""
    depth, table = 0, ""
    for number, line in enumerate(text.splitlines(), start=1):
        header = _TABLE_HEADER.match(line) if depth == 0 else None
        if header:
            table = header.group(1).strip()
            continue
        in_string = False
        for char in line:
            if char == '"':
                in_string = not in_string
            elif not in_string and char in "[{":
                depth += 1
                if depth > _DEEP:
                    key = line.split("=", 1)[0].strip() if "=" in line else ""
                    if not key or "[" in key:
                        return f"line {number}"
                    return f"{_bounded('.'.join(filter(None, (table, key))))} (line {number})"
            elif not in_string and char in "]}":
                depth = max(0, depth - 1)
    return "a value"


def _special(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def validation_problems(path: Path | str, error: ValidationError, model: type[BaseModel] | None = None) -> list[str]:
    """Turn a pydantic ValidationError into lines 'FILE: field.path = VALUE: message'.

    The messages are the project's words, not pydantic's (`_message`); a value is shown
    as the file writes it, a table by its name only, and cut short (`_shown`); an
    unknown field or table gets "did you mean ..." from `model`'s field names there.
    """
    problems = []
    path = shown_path(path)
    for item in error.errors():
        loc = tuple(item["loc"])
        field = _bounded(".".join(str(part) for part in loc) or "(top level)")
        value = item.get("input")
        if item["type"] == "missing":
            problems.append(f"{path}: {field}: required field is missing")
        elif item["type"] == "extra_forbidden":
            table = isinstance(value, dict)
            what = f"unknown table [{field}]" if table else f"unknown field (value {_shown(value)})"
            hint = _did_you_mean(model, loc, table)
            problems.append(f"{path}: {field}: {what}{hint}")
        else:
            unit = _unit_at(model, loc)
            shown = _shown(value)
            if unit and isinstance(value, float):  # a quantity parsed to SI: say in which unit
                shown = f"{shown} {unit}"
            problems.append(f"{path}: {field} = {shown}: {_message(item, unit)}")
    return problems


# pydantic's error types in the project's words (their `msg` says "Input should be ...").
_MESSAGES = {
    "int_type": "not a whole number",
    "int_parsing": "not a whole number",
    "int_from_float": "not a whole number",
    "float_type": "not a number",
    "float_parsing": "not a number",
    "finite_number": "not a finite number",
    "string_type": "not text (write it in quotes)",
    "bool_type": "not true or false",
    "bool_parsing": "not true or false",
    "list_type": "not a list (write it in brackets: [...])",
    "tuple_type": "not a list (write it in brackets: [...])",
    "dict_type": "not a table",
    "model_type": "not a table",
    "model_attributes_type": "not a table",
    "greater_than": "must be greater than {gt}",
    "greater_than_equal": "must be at least {ge}",
    "less_than": "must be less than {lt}",
    "less_than_equal": "must be at most {le}",
    "too_short": "must have at least {min_length} item(s)",
    "too_long": "must have at most {max_length} item(s)",
    "string_too_short": "must have at least {min_length} character(s)",
    "string_too_long": "must have at most {max_length} character(s)",
    "multiple_of": "must be a multiple of {multiple_of}",
    "literal_error": "must be one of {expected}",
    "enum": "must be one of {expected}",
    "union_tag_invalid": "must be one of {expected_tags}",
    "frozen_instance": "cannot be changed",
    "string_pattern_mismatch": "must match the pattern {pattern}",
}


_LIMITS = {"gt", "ge", "lt", "le"}


def _message(item: Any, unit: str = "") -> str:
    """One validation error's message, in the project's words (a limit with its SI `unit`)."""
    ctx = item.get("ctx") or {}
    template = _MESSAGES.get(item["type"])
    if template is not None:
        try:
            return template.format(
                **{key: _plain(value) + (f" {unit}" if unit and key in _LIMITS else "") for key, value in ctx.items()}
            )
        except (KeyError, IndexError, ValueError):
            pass
    message = str(item["msg"]).removeprefix("Value error, ").removeprefix("Assertion failed, ")
    return message.replace("Input should be", "must be")  # any other pydantic wording


def _plain(value: Any) -> str:
    """A limit from pydantic's context (a number, or the choices as pydantic lists them)."""
    return f"{value:g}" if isinstance(value, float) else str(value)


def _bounded(text: str, limit: int = 120) -> str:
    """A field's dotted name for a message, cut in the middle past `limit` characters (a key may be 1 MB)."""
    return text if len(text) <= limit else f"{text[:70]}...{text[-30:]} ({len(text)} characters)"


def _did_you_mean(model: type[BaseModel] | None, loc: tuple[Any, ...], table: bool = False) -> str:
    """'; did you mean 'NAME'?' (or [TABLE]) for the field or table at `loc`, from the model's names there."""
    if model is None or not loc or not isinstance(loc[-1], str):
        return ""
    names = sorted(_field_names(model, loc[:-1]))
    close = difflib.get_close_matches(loc[-1], names, n=1, cutoff=0.6)
    if not close:
        close = [name for name in names if name.lower() == loc[-1].lower()]
    if not close:
        return ""
    if table:
        return f"; did you mean [{'.'.join([*(str(part) for part in loc[:-1]), close[0]])}]?"
    return f"; did you mean {close[0]!r}?"


def _models_at(model: type[BaseModel], loc: tuple[Any, ...]) -> list[type[BaseModel]]:
    """The models of the table at `loc` below `model` (several, for a union)."""
    models: list[type[BaseModel]] = [model]
    for part in loc:
        if isinstance(part, int):  # an item of a list of tables: the list's annotation named its model
            continue
        below: list[type[BaseModel]] = []
        for current in models:
            field = _field_of(current, str(part))
            if field is not None:
                below.extend(_models_in(field.annotation))
        models = below
    return models


def _field_of(model: type[BaseModel], name: str) -> FieldInfo | None:
    return model.model_fields.get(name) or next((f for f in model.model_fields.values() if f.alias == name), None)


def _field_names(model: type[BaseModel], loc: tuple[Any, ...]) -> set[str]:
    """The field names (and aliases) of the table at `loc` below `model`."""
    return {field.alias or name for current in _models_at(model, loc) for name, field in current.model_fields.items()}


def _unit_at(model: type[BaseModel] | None, loc: tuple[Any, ...]) -> str:
    """The SI unit of the quantity field at `loc` ("" for a plain number, text or a fraction)."""
    if model is None or not loc or not isinstance(loc[-1], str):
        return ""
    for current in _models_at(model, loc[:-1]):
        field = _field_of(current, loc[-1])
        for marker in field.metadata if field is not None else ():
            if isinstance(marker, SIUnit) and marker.unit != "1":
                return marker.unit
    return ""


def _models_in(annotation: Any, depth: int = 0) -> list[type[BaseModel]]:
    """The pydantic models an annotation names: X, X | None, list[X], dict[str, X], Annotated[X, ...]."""
    if depth > 5 or annotation is None:
        return []
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    found: list[type[BaseModel]] = []
    for argument in typing.get_args(annotation):
        found.extend(_models_in(argument, depth + 1))
    return found


def _shown(value: Any, limit: int = 80) -> str:
    """The value as the file writes it (true, [1, 2], {a = 1}), cut to `limit` characters
    (a mutated file can hold megabytes)."""
    text = _toml_like(value, limit + 1)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _toml_like(value: Any, budget: int) -> str:
    """`value` written about as TOML writes it, stopping once `budget` characters are out."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        items = [(f"{_key(str(key))} = ", item) for key, item in value.items()]
        return "{" + _joined(items, budget) + "}"
    if isinstance(value, list | tuple):
        return "[" + _joined([("", item) for item in value], budget) + "]"
    text = f"{value:.6g}" if isinstance(value, float) else repr(value)  # a parsed quantity: not 9.999999999999999e-05
    return text if len(text) <= budget else text[:budget]


def _joined(items: list[tuple[str, Any]], budget: int) -> str:
    """The items of a table or list, comma-separated, "..." for those past `budget` characters."""
    parts: list[str] = []
    used = 2
    for prefix, item in items:
        if used > budget:
            parts.append("...")
            break
        part = prefix + _toml_like(item, budget - used)
        parts.append(part)
        used += len(part) + 2
    return ", ".join(parts)


def _key(key: str) -> str:
    shown = key if key.replace("_", "").replace("-", "").isalnum() else repr(key)
    return shown if len(shown) <= 40 else shown[:37] + "..."


def load_model(path: Path | str, model: type[ModelT], data: dict[str, Any] | None = None) -> ModelT:
    """Validate TOML `path` (or already-read `data`) as `model`; ConfigError lists every problem."""
    path = Path(path)
    raw = read_toml(path) if data is None else data
    try:
        # A file must write its units (`FILE_CONTEXT`); Python callers pass SI floats.
        return model.model_validate(raw, context=FILE_CONTEXT)
    except ValidationError as exc:
        raise ConfigError(validation_problems(path, exc, model)) from None
