"""Argument types for file and folder arguments, checked while the command line is parsed.

So a missing file, a folder where a file is wanted (`dea-bench run protocols/`) or a
file where a folder is wanted is one line and exit 2 before anything is opened.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

_SHOWN = 4  # how many of a folder's candidate files to name in the message


def existing_file(what: str, suffixes: tuple[str, ...] = ()) -> Callable[[str], Path]:
    """Return an argparse type: an existing regular file (`what` names it in the message).

    A folder given instead is refused, naming up to four files in it with `suffixes`.
    """

    def check(text: str) -> Path:
        path = Path(text)
        if path.is_dir():
            candidates = sorted(p.name for p in path.iterdir() if p.is_file() and p.suffix in suffixes)
            hint = ""
            if candidates:
                more = ", ..." if len(candidates) > _SHOWN else ""
                hint = f" (it holds {', '.join(candidates[:_SHOWN])}{more})"
            raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a {what}{hint}")
        if not path.exists():
            raise argparse.ArgumentTypeError(f"{what} {text!r} does not exist")
        if not path.is_file():
            raise argparse.ArgumentTypeError(f"{what} {text!r} is not a regular file")
        return path

    return check


def existing_dir(what: str) -> Callable[[str], Path]:
    """Return an argparse type: an existing folder."""

    def check(text: str) -> Path:
        path = Path(text)
        if not path.exists():
            raise argparse.ArgumentTypeError(f"{what} {text!r} does not exist")
        if not path.is_dir():
            raise argparse.ArgumentTypeError(f"{what} {text!r} is a file, not a folder")
        return path

    return check


def output_dir(what: str) -> Callable[[str], Path]:
    """Return an argparse type: a folder to write into (it may not exist yet, but is not a file)."""

    def check(text: str) -> Path:
        path = Path(text)
        if path.exists() and not path.is_dir():
            raise argparse.ArgumentTypeError(f"{what} {text!r} is a file, not a folder")
        return path

    return check
