"""Odd inputs (issue 27): symbolic links that loop or lead to a folder, and TOML files that
nest 20,000 deep. Each is refused through the command line with exit 2 and one line that
names the file (and the field that named it), never a traceback."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from dea_bench.cli import main
from dea_bench.core.fileio import MAX_NESTING, FileUnusable, read_toml

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL = ROOT / "protocols" / "default-sweep.toml"
DEEP = 20_000
LOOP = "not a usable path (a loop of symbolic links: it leads back to itself)"
NESTED = (
    f"more than {MAX_NESTING} tables or lists inside one another: no protocol, bench or material file nests so deep"
)


def _refusal(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """The one line of a refusal (exit 2, nothing on stdout)."""
    try:
        code = main(argv)
    except SystemExit as exc:  # refused while the arguments were parsed
        code = int(exc.code or 0)
    captured = capsys.readouterr()
    assert code == 2, captured
    assert captured.out == "" and "Traceback" not in captured.err
    (line,) = captured.err.strip().splitlines()
    assert len(line) < 400, line
    return line


def _material_protocol(tmp_path: Path, material: str = "material.toml") -> Path:
    lines = [line for line in PROTOCOL.read_text(encoding="utf-8").splitlines() if not line.startswith("modulus")]
    lines.insert(lines.index("[specimen]") + 1, f'material = "{material}"')
    path = tmp_path / "p.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# ---- symbolic links ----------------------------------------------------------------------


def _loop(tmp_path: Path, name: str) -> Path:
    """name -> name.other -> name: a loop of two links."""
    (tmp_path / name).symlink_to(tmp_path / f"{name}.other")
    (tmp_path / f"{name}.other").symlink_to(tmp_path / name)
    return tmp_path / name


@pytest.mark.parametrize(
    ("target", "why"),
    [("loop", LOOP), ("self", LOOP), ("folder", "is a folder, not a TOML file"), ("nothing", "file not found")],
)
def test_a_material_that_is_a_link_loop_or_a_link_to_a_folder_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, target: str, why: str
) -> None:
    material = tmp_path / "material.toml"
    if target == "loop":
        _loop(tmp_path, "material.toml")
    elif target == "self":
        material.symlink_to(material)
    elif target == "folder":
        (tmp_path / "films").mkdir()
        material.symlink_to(tmp_path / "films")
    else:
        material.symlink_to(tmp_path / "gone.toml")
    protocol = _material_protocol(tmp_path)
    line = _refusal(capsys, ["check", str(protocol)])
    assert line == f"dea-bench check: error: {protocol}: specimen.material = 'material.toml': {why}"


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero here")
def test_a_material_that_links_to_a_device_is_not_read(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "material.toml").symlink_to("/dev/zero")  # read whole, it would never end
    protocol = _material_protocol(tmp_path)
    line = _refusal(capsys, ["check", str(protocol)])
    assert line.endswith("specimen.material = 'material.toml': is a device, not a regular file: not read")


@pytest.mark.parametrize(
    ("argv", "names"),
    [
        (["check", "{p}"], "argument protocol: protocol file"),
        (["run", "{p}"], "argument protocol: protocol file"),
        (["check", str(PROTOCOL), "--bench", "{p}"], "argument --bench: bench file"),
        (["report", "{p}"], "argument run_dir: run folder"),
        (["runs", "{p}"], "argument folder: runs folder"),
        (["run", str(PROTOCOL), "--out", "{p}"], "argument --out: run folder"),
    ],
)
def test_an_argument_that_is_a_link_loop_says_so(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], names: str
) -> None:
    loop = _loop(tmp_path, "a.toml")
    line = _refusal(capsys, [a.format(p=loop) for a in argv])
    assert line.endswith(f"{names} '{loop}': {LOOP}"), line  # not "does not exist"


def test_an_argument_that_links_to_nothing_names_the_link_and_its_target(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    link = tmp_path / "p.toml"
    link.symlink_to("moved-away.toml")
    line = _refusal(capsys, ["check", str(link)])
    assert line.endswith(f"protocol file '{link}' is a symbolic link to 'moved-away.toml', which does not exist")


# ---- TOML nested 20,000 deep --------------------------------------------------------------

_DOTTED = ".".join(["a"] * DEEP)


@pytest.mark.parametrize(
    ("added", "where"),
    [
        (f"{_DOTTED} = 1", "voltage.a.a..."),  # the file's last table is [voltage]
        (f"[{_DOTTED}]\nx = 1", "a.a.a..."),
        (f"[[{_DOTTED}]]\nx = 1", "a.a.a..."),
        (f"[metadata]\n{_DOTTED} = 1", "metadata.a.a..."),  # a table that keeps any key, in run.json
        (f"x = {{{_DOTTED} = 1}}", "voltage.x.a..."),
        ("x = " + "[" * 40 + "]" * 40, "voltage.x[0]..."),  # deeper than any file, not deep enough to recurse
        ("x = " + "[" * DEEP + "]" * DEEP, "voltage.x (line "),  # tomllib itself recurses
        ("x = " + "{a = " * DEEP + "1" + "}" * DEEP, "voltage.x (line "),
    ],
    ids=["dotted-key", "table", "array-of-tables", "metadata", "inline-dotted", "arrays-40", "arrays", "inline"],
)
def test_a_protocol_nested_20000_deep_is_one_line_naming_the_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, added: str, where: str
) -> None:
    protocol = tmp_path / "p.toml"
    protocol.write_text(PROTOCOL.read_text(encoding="utf-8") + "\n" + added + "\n", encoding="utf-8")
    line = _refusal(capsys, ["check", str(protocol)])
    assert line.startswith(f"dea-bench check: error: {protocol}: ") and where in line, line
    assert line.endswith(NESTED) or line.endswith("nested too deep to read"), line


def test_a_bench_and_a_material_file_nested_20000_deep_are_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bench = tmp_path / "bench.toml"
    bench.write_text((ROOT / "benches" / "simulated.toml").read_text(encoding="utf-8") + f"\n{_DOTTED} = 1\n")
    line = _refusal(capsys, ["check", str(PROTOCOL), "--bench", str(bench)])
    assert line.startswith(f"dea-bench check: error: {bench}: ") and line.endswith(NESTED), line
    (tmp_path / "material.toml").write_text(f'{_DOTTED} = 1\n[material]\nyoungs_modulus = "0.8MPa"\n')
    protocol = _material_protocol(tmp_path)
    line = _refusal(capsys, ["check", str(protocol)])
    assert line == (
        f"dea-bench check: error: {protocol}: specimen.material = 'material.toml': a.a.a... (line 1): {NESTED}"
    )


def test_the_nesting_limit_leaves_every_shipped_file_alone() -> None:
    for path in [*(ROOT / "protocols").glob("*.toml"), *(ROOT / "benches").glob("*.toml")]:
        read_toml(path)


def test_nesting_at_the_limit_is_read_one_more_is_not(tmp_path: Path) -> None:
    path = tmp_path / "f.toml"
    path.write_text(".".join(["k"] * (MAX_NESTING + 1)) + " = 1\n")  # tables k, k.k, ... 32 deep
    read_toml(path)
    path.write_text(".".join(["k"] * (MAX_NESTING + 2)) + " = 1\n")
    with pytest.raises(FileUnusable, match=r"k\.k\.k\.\.\. \(line 1\): more than"):
        read_toml(path)


def test_a_long_dotted_line_inside_a_multi_line_string_is_text(tmp_path: Path) -> None:
    path = tmp_path / "f.toml"
    line = ".".join(["k"] * 40) + " = 1"
    path.write_text(f"notes = \"\"\"\n{line}\n\"\"\"\nother = '''\n{line}\n'''\n")
    assert read_toml(path) == {"notes": line + "\n", "other": line + "\n"}
