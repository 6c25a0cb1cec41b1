"""Every command's --help says what it does, its units and its exit codes; the README's
command table shows every flag (issue 25, item 12)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from dea_bench.cli import COMMANDS, build_parser, main

ROOT = Path(__file__).resolve().parents[2]


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    """Every subcommand's parser by its words ("run", "sim serve"), all registered in full."""
    found: dict[str, argparse.ArgumentParser] = {}

    def walk(parser: argparse.ArgumentParser, words: str) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, child in action.choices.items():
                    found[f"{words} {name}".strip()] = child
                    walk(child, f"{words} {name}")

    walk(build_parser(None), "")
    return found


SUBCOMMANDS = _subcommands()


def _help(capsys: pytest.CaptureFixture[str], words: str) -> str:
    with pytest.raises(SystemExit) as stop:
        main([*words.split(), "--help"])
    assert stop.value.code == 0
    return capsys.readouterr().out


def test_every_command_is_walked() -> None:
    assert set(COMMANDS) <= set(SUBCOMMANDS) and "sim serve" in SUBCOMMANDS


@pytest.mark.parametrize("words", ["", *SUBCOMMANDS])
def test_every_help_says_what_it_does_its_units_and_its_exit_codes(words: str, capsys) -> None:
    text = _help(capsys, words)
    assert "exit codes:" in text, words
    assert re.search(r"\bunits?\b", text), words  # where its numbers' units are said
    description = text.split("\n\n")[1]  # after the usage: what it does, a sentence at least
    assert not description.startswith(("positional arguments", "options")) and len(description) > 40, words
    codes = text.split("exit codes:", 1)[1]
    assert re.search(r"^\s+0\s", codes, re.M), words  # the codes are listed, 0 first
    assert all(len(line) <= 100 for line in text.splitlines()), words


def _readme_rows() -> dict[str, str]:
    """The README's command table: the row of each command, by its words."""
    rows: dict[str, str] = {}
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for line in text.splitlines():
        match = re.match(r"\| `dea-bench ([a-z-]+(?: serve)?)", line)
        if match:
            rows[match.group(1)] = line
    return rows


@pytest.mark.parametrize("words", [w for w, p in SUBCOMMANDS.items() if w != "sim"])
def test_the_readme_table_shows_every_flag_of_every_command(words: str) -> None:
    rows = _readme_rows()
    assert words in rows, f"the README's command table has no row for `dea-bench {words}`"
    parser = SUBCOMMANDS[words]
    flags = [
        max(action.option_strings, key=len)
        for action in parser._actions
        if action.option_strings and "--help" not in action.option_strings
    ]
    missing = [flag for flag in flags if flag not in rows[words]]
    assert not missing, f"`dea-bench {words}`: the README's table lacks {missing}"
