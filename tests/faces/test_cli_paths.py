"""Paths that the system refuses or that are no files (issue 25, item 11's simpler parts):
a file name of 300 characters, a path of 5,000, a NUL byte in a `material` path, and a
`material` that names a FIFO or a device. Each ends with exit 2 and one bounded line naming
the file and the argument or field; nothing is opened that is not a regular file."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from dea_bench.cli import main

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = ROOT / "protocols" / "default-sweep.toml"
LONG_NAME = "a" * 300
LONG_PATH = "/".join(["abcdefghij"] * 500)  # 5,499 characters, every name short


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.strip().splitlines()
    assert len(line) < 300, line  # the path is not echoed whole
    return line


@pytest.mark.parametrize(
    ("argv", "names"),
    [
        (["check", "{p}.toml"], "protocol file"),
        (["run", "{p}.toml"], "protocol file"),
        (["check", str(PROTOCOL), "--bench", "{p}.toml"], "bench file"),
        (["run", str(PROTOCOL), "--out", "{p}"], "run folder"),
        (["report", "{p}"], "run folder"),
        (["runs", "{p}"], "runs folder"),
        (["measure", "{p}.png", "--pipe-radius", "16mm"], "image"),
        (["fit-modulus", "{p}.csv"], "CSV file"),
        (["sim", "serve", "--bench", "{p}.toml"], "bench file"),
        (["benchmark", "runner", "--out", "{p}"], "output folder"),
    ],
)
@pytest.mark.parametrize(
    ("path", "why"),
    [(LONG_NAME, "a name in it is 30"), (LONG_PATH, "bytes; the system allows 4096")],
    ids=["name-300", "path-5000"],
)
def test_a_path_too_long_is_one_line_naming_the_argument(capsys, argv, names, path, why) -> None:
    line = _one_line(capsys, [a.format(p=path) for a in argv])
    assert f"{names} 'a" in line and "characters)" in line and why in line, line


def _toml_string(text: str) -> str:
    return '"' + text.replace("\x00", "\\u0000") + '"'


def _material_protocol(tmp_path: Path, material: str) -> Path:
    text = PROTOCOL.read_text(encoding="utf-8")
    lines = [line for line in text.splitlines() if not line.startswith("modulus")]
    at = lines.index("[specimen]") + 1
    lines.insert(at, f"material = {_toml_string(material)}")
    path = tmp_path / "p.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("material", "why"),
    [
        ("a\x00b.toml", "not a usable path (it holds a NUL byte)"),
        (LONG_NAME + ".toml", "not a usable path (a name in it is 305 bytes; the system allows 255)"),
        (LONG_PATH, "bytes; the system allows 4096)"),
        ("/dev/null", "is a device, not a regular file: not read"),
        (".", "is a folder, not a TOML file"),
    ],
    ids=["nul", "name-300", "path-5000", "device", "folder"],
)
def test_a_material_that_is_no_usable_file_is_one_line_naming_the_field(capsys, tmp_path, material, why) -> None:
    protocol = _material_protocol(tmp_path, material)
    assert main(["check", str(protocol)]) == 2
    captured = capsys.readouterr()
    (line,) = captured.err.strip().splitlines()
    assert line.startswith(f"dea-bench check: error: {protocol}: specimen.material = ") and line.endswith(why)
    assert len(line) < 250 + len(str(protocol)), line  # the material's path is not echoed whole


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_a_material_that_names_a_fifo_is_refused_not_waited_on(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "material.toml")
    protocol = _material_protocol(tmp_path, "material.toml")
    # In a child process with a timeout: opening the FIFO to read would wait for a writer forever.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run(
        [sys.executable, "-m", "dea_bench", "check", str(protocol)],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip() == (
        f"dea-bench check: error: {protocol}: specimen.material = 'material.toml': "
        "is a FIFO (named pipe), not a regular file: not read"
    )


@pytest.mark.parametrize(
    ("material", "why"),
    [
        ("a\x00b.toml", "not a usable path (it holds a NUL byte)"),
        (LONG_NAME + ".toml", "not a usable path (a name in it is 305 bytes; the system allows 255)"),
        ("/dev/null", "there is something there that is not a regular file: not written"),
    ],
    ids=["nul", "name-300", "device"],
)
def test_a_uniaxial_study_refuses_a_material_file_it_could_not_write_before_it_starts(
    capsys, tmp_path, material, why
) -> None:
    text = (ROOT / "protocols" / "paper-fig2-uniaxial.toml").read_text(encoding="utf-8")
    lines = [
        f"material = {_toml_string(material)}" if line.startswith("material =") else line for line in text.splitlines()
    ]
    protocol = tmp_path / "u.toml"
    protocol.write_text("\n".join(lines) + "\n", encoding="utf-8")
    assert main(["check", str(protocol)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"dea-bench check: error: {protocol}: material = ") and line.endswith(why), line
