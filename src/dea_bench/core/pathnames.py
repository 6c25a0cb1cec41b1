"""Paths in messages: shown bounded, and why one could not be used, in words.

Standard library only: the command line's argument checks use it before anything heavy loads.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

__all__ = ["LINK_LOOP", "MAX_SHOWN_PATH", "NAME_MAX", "PATH_MAX", "path_problem", "shown_path"]

NAME_MAX = 255  # bytes in one file or folder name (Linux, macOS; Windows counts characters)
PATH_MAX = 4096  # bytes in a whole path (Linux)

# Why a path whose symbolic links lead back to themselves (a -> b -> a) was not used.
LINK_LOOP = "not a usable path (a loop of symbolic links: it leads back to itself)"

# A path is shown whole up to this many characters, else its start and end with its length.
MAX_SHOWN_PATH = 120


def shown_path(path: Path | str, *, quoted: bool = False) -> str:
    """`path` for a message: as given (in quotes with `quoted`, and always when it holds a
    NUL or a line break), cut to its start and end, with its length in characters, when
    longer than MAX_SHOWN_PATH characters."""
    text = str(path)
    shown = repr(text) if quoted or any(c in text for c in "\x00\n\r") else text
    if len(shown) <= MAX_SHOWN_PATH:
        return shown
    return f"{shown[:70]}...{shown[-30:]} ({len(text)} characters)"


def path_problem(exc: BaseException) -> str:
    """Why a path could not be used, in words (a NUL byte, a name too long, a loop of
    symbolic links, the OS's reason)."""
    if isinstance(exc, ValueError):  # os.fspath/open refuse an embedded NUL byte
        return "not a usable path (it holds a NUL byte)"
    if isinstance(exc, RuntimeError) and "Symlink loop" in str(exc):  # pathlib's resolve() (Python < 3.13)
        return LINK_LOOP
    if isinstance(exc, OSError):
        if exc.errno == errno.ENAMETOOLONG:
            return _too_long(exc.filename)
        if exc.errno == errno.ELOOP:
            return LINK_LOOP
        if isinstance(exc, FileNotFoundError):
            return "file not found"
        if isinstance(exc, PermissionError):
            return "permission denied"
        if isinstance(exc, NotADirectoryError):
            return "not a usable path (a part of it is a file, not a folder)"
        return f"cannot be read ({exc.strerror or type(exc).__name__})"
    return f"cannot be read ({type(exc).__name__})"


def _too_long(filename: object) -> str:
    """Which limit a path too long for the system broke: a name's 255 bytes or the path's 4096."""
    try:
        encoded = os.fsencode(filename)  # type: ignore[arg-type]
    except TypeError:
        return "not a usable path (too long for the system)"
    longest = max((len(part) for part in encoded.split(b"/")), default=0)
    if longest > NAME_MAX:
        return f"not a usable path (a name in it is {longest} bytes; the system allows {NAME_MAX})"
    return f"not a usable path ({len(encoded)} bytes; the system allows {PATH_MAX})"
