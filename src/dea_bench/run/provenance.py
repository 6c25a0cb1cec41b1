"""Where a run's code and input came from: the git commit and the content hashes in run.json.

The commit is the checkout's when dea-bench runs from one (an editable install, or
PYTHONPATH=src), else the one setuptools-scm stamped into the package when it was built
(`pip install .`, a wheel): src/dea_bench/_build_stamp.py, written by the build and not
tracked (pyproject.toml, [tool.setuptools_scm]). Standard library only.
"""

from __future__ import annotations

import hashlib
import importlib
import subprocess
from pathlib import Path
from typing import Any

__all__ = ["build_stamp", "code_commit", "content_sha256", "git_commit", "parse_build_stamp"]

_PACKAGE = Path(__file__).resolve().parents[1]  # src/dea_bench, or site-packages/dea_bench


def git_commit(folder: Path | None = None) -> dict[str, Any] | None:
    """Return the git commit of the source tree dea-bench runs from, or None outside a checkout.

    {"commit": hex, "dirty": bool, "from": "checkout"}: an editable install in a working
    copy records which code ran, uncommitted changes included as a flag. An installed
    wheel has no checkout: its commit is the one stamped when it was built (`build_stamp`).
    """
    folder = folder or _PACKAGE
    try:
        # The package's own files must be tracked: an installed copy under a venv that
        # sits inside some other checkout is not that checkout's code.
        subprocess.run(
            ["git", "-C", str(folder), "ls-files", "--error-unmatch", "__init__.py"],
            capture_output=True,
            timeout=5,
            check=True,
        )
        commit = subprocess.run(
            ["git", "-C", str(folder), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(folder), "status", "--porcelain", "--untracked-files=no", "."],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(status.strip()), "from": "checkout"} if commit else None


def parse_build_stamp(version: str, commit: str | None) -> dict[str, Any] | None:
    """Return {"commit", "dirty", "from": "build"} from what setuptools-scm stamped, or None.

    `commit` is its short node ("g" and ten hex digits for git); the tree was dirty when
    the version's local part carries the date (`node-and-date`: "+gHASH.dYYYYMMDD").
    A build without git stamps no commit: None.
    """
    if not commit:
        return None
    node = commit[1:] if commit.startswith("g") and all(c in "0123456789abcdef" for c in commit[1:]) else commit
    local = version.partition("+")[2]
    dirty = any(part[:1] == "d" and part[1:].isdigit() for part in local.split("."))
    return {"commit": node, "dirty": dirty, "from": "build"}


def build_stamp() -> dict[str, Any] | None:
    """Return the commit stamped into the installed package at build time, or None.

    setuptools-scm writes dea_bench/_build_stamp.py when the package is built or
    installed (pyproject.toml, [tool.setuptools_scm]); a source tree never built has none.
    """
    try:
        stamp = importlib.import_module("dea_bench._build_stamp")
    except ImportError:
        return None
    return parse_build_stamp(str(getattr(stamp, "version", "")), getattr(stamp, "commit", None))


def code_commit() -> dict[str, Any] | None:
    """Return the commit the running code came from: the checkout's when it runs from one
    (an editable install's stamp is as old as its install), else the build's stamp."""
    return git_commit() or build_stamp()


def content_sha256(text: str | None) -> str | None:
    """Return the SHA-256 (hex) of `text` as UTF-8, the content run.json records; None for None."""
    return None if text is None else hashlib.sha256(text.encode("utf-8")).hexdigest()
