"""Argument types for file and folder arguments, checked while the command line is parsed.

So a missing file, a folder where a file is wanted (`dea-bench run protocols/`) or a
file where a folder is wanted is one line and exit 2 before anything is opened.
"""

from __future__ import annotations

import argparse
import errno
import os
from collections.abc import Callable
from pathlib import Path

from dea_bench.core.pathnames import NAME_MAX, path_problem, shown_path

_SHOWN = 4  # how many of a folder's candidate files to name in the message


def _quoted(text: str) -> str:
    """The argument as typed, quoted, and bounded (a 5,000-character path is not echoed whole)."""
    return shown_path(text, quoted=True)


def _refuse(what: str, text: str, exc: BaseException) -> argparse.ArgumentTypeError:
    """The one line for an argument whose path the system refuses (too long, a NUL byte, ...)."""
    return argparse.ArgumentTypeError(f"{what} {_quoted(text)}: {path_problem(exc)}")


def _missing(what: str, text: str, path: Path) -> argparse.ArgumentTypeError:
    """The one line for a path that `Path.exists()` calls missing: missing, a symbolic link to
    nothing, or a loop of symbolic links (a -> b -> a), which `exists()` does not tell apart."""
    try:
        os.stat(path)
    except FileNotFoundError:
        if os.path.islink(path):
            target = shown_path(os.readlink(path), quoted=True)
            return argparse.ArgumentTypeError(
                f"{what} {_quoted(text)} is a symbolic link to {target}, which does not exist"
            )
    except (OSError, ValueError) as exc:  # a loop of links, a part of it not a folder, ...
        return _refuse(what, text, exc)
    return argparse.ArgumentTypeError(f"{what} {_quoted(text)} does not exist")


def existing_file(what: str, suffixes: tuple[str, ...] = ()) -> Callable[[str], Path]:
    """Return an argparse type: an existing regular file (`what` names it in the message).

    A folder given instead is refused, naming up to four files in it with `suffixes`; so
    is a FIFO, device or socket (never opened), and a path the system refuses.
    """

    def check(text: str) -> Path:
        path = Path(text)
        try:
            if path.is_dir():
                candidates = sorted(p.name for p in path.iterdir() if p.is_file() and p.suffix in suffixes)
                hint = ""
                if candidates:
                    more = ", ..." if len(candidates) > _SHOWN else ""
                    hint = f" (it holds {', '.join(candidates[:_SHOWN])}{more})"
                raise argparse.ArgumentTypeError(f"{_quoted(text)} is a folder, not a {what}{hint}")
            if not path.exists():
                raise _missing(what, text, path)
            if not path.is_file():
                raise argparse.ArgumentTypeError(f"{what} {_quoted(text)} is not a regular file")
        except (OSError, ValueError) as exc:
            raise _refuse(what, text, exc) from None
        return path

    return check


def existing_dir(what: str) -> Callable[[str], Path]:
    """Return an argparse type: an existing folder."""

    def check(text: str) -> Path:
        path = Path(text)
        try:
            if not path.exists():
                raise _missing(what, text, path)
            if not path.is_dir():
                raise argparse.ArgumentTypeError(f"{what} {_quoted(text)} is a file, not a folder")
        except (OSError, ValueError) as exc:
            raise _refuse(what, text, exc) from None
        return path

    return check


def output_dir(what: str) -> Callable[[str], Path]:
    """Return an argparse type: a folder to write into (it may not exist yet, but is not a file),
    with a name the system accepts (each part at most 255 bytes)."""

    def check(text: str) -> Path:
        path = Path(text)
        try:
            if path.exists() and not path.is_dir():
                raise argparse.ArgumentTypeError(f"{what} {_quoted(text)} is a file, not a folder")
            if os.path.lexists(path) and not path.exists():  # a link to nothing, or a loop: no folder can be made there
                raise _missing(what, text, path)
        except (OSError, ValueError) as exc:
            raise _refuse(what, text, exc) from None
        if any(len(os.fsencode(part)) > NAME_MAX for part in path.parts):
            raise _refuse(what, text, OSError(errno.ENAMETOOLONG, "File name too long", text))
        return path

    return check
