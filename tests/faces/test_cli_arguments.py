"""File arguments are checked before anything starts; --version; a camera source on a simulated bench."""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import pytest

from dea_bench.bench.config import load_bench
from dea_bench.cli import main
from dea_bench.core.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def _one_error_line(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    (line,) = captured.err.strip().splitlines()
    return line


def test_version_is_the_installed_distribution(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"dea-bench {metadata.version('dea-bench')}"


def test_a_folder_given_as_the_protocol_names_its_protocols(capsys):
    line = _one_error_line(capsys, ["run", str(ROOT / "protocols")])
    assert "is a folder, not a protocol file" in line and "default-sweep.toml" in line


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["run", "missing.toml"], "protocol file 'missing.toml' does not exist"),
        (["check", "missing.toml"], "protocol file 'missing.toml' does not exist"),
        (["run", "{proto}", "--bench", "missing.toml"], "bench file 'missing.toml' does not exist"),
        (["run", "{proto}", "--bench", "{root}/benches"], "is a folder, not a bench file"),
        (["run", "{proto}", "--out", "{proto}"], "is a file, not a folder"),
        (["report", "{proto}"], "is a file, not a folder"),
        (["report", "no-such-run"], "run folder 'no-such-run' does not exist"),
        (["measure", "nope.png", "--pipe-radius", "16mm"], "image 'nope.png' does not exist"),
        (["fit-modulus", "{root}/protocols"], "is a folder, not a CSV file"),
        (["sim", "serve", "--bench", "nope.toml"], "bench file 'nope.toml' does not exist"),
    ],
)
def test_every_file_argument_is_checked_before_anything_starts(capsys, tmp_path, argv, words):
    proto = ROOT / "protocols" / "default-sweep.toml"
    argv = [a.format(proto=proto, root=ROOT) for a in argv]
    line = _one_error_line(capsys, argv)
    assert words in line
    assert not (tmp_path / "runs").exists()


def test_a_camera_source_on_a_simulated_bench_is_refused_not_ignored(tmp_path):
    path = tmp_path / "bench.toml"
    path.write_text('[camera]\nsource = "/no/such/folder"\n[simulation]\n')
    with pytest.raises(ConfigError) as info:
        load_bench(path)
    (problem,) = info.value.problems
    assert "camera.source = '/no/such/folder'" in problem and "simulated bench" in problem


def test_a_simulated_bench_keeps_its_camera_size(tmp_path):
    path = tmp_path / "bench.toml"
    path.write_text("[camera]\nwidth = 640\nheight = 480\n[simulation]\n")
    assert load_bench(path).camera.width == 640
