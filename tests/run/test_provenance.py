"""run.json names the code's commit after any install, and the protocol's and bench file's content hashes.

From a checkout the commit is git's; from a built package (`pip install .`, a wheel) it is
the one setuptools-scm stamped into it when it was built (issue 25, item 3).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

from dea_bench.cli import main
from dea_bench.run.provenance import parse_build_stamp

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

ROOT = Path(__file__).resolve().parents[2]

QUICK = """
name = "quick"
pressure = "1.37kPa"
frames_per_step = 1
[specimen]
radius = "16mm"
thickness = "100um"
modulus = "0.8MPa"
[voltage]
steps = ["0kV", "1kV"]
dwell = "0.5s"
ramp_rate = "1kV/s"
ramp_step = "500V"
[settling]
settle = "0.5s"
"""

BENCH = """
[amplifier]
max_output_v = "3kV"
[amplifier.voltage_monitor]
[amplifier.current_monitor]
[meter]
[transducer]
[camera]
width = 640
height = 480
[simulation]
[simulation.camera]
metres_per_pixel = "100um"
"""


@pytest.mark.parametrize(
    ("version", "commit", "expected"),
    [
        ("0.1.0.post1.dev351+gf002fc105", "gf002fc105", {"commit": "f002fc105", "dirty": False, "from": "build"}),
        ("0.1.0.post1.dev351+gf002fc105.d20261222", "gf002fc105", {"commit": "f002fc105", "dirty": True}),
        ("0.2.0", "gabcdef1234", {"commit": "abcdef1234", "dirty": False}),  # exactly on a tag, clean
        ("0.2.0+d20261222", "gabcdef1234", {"commit": "abcdef1234", "dirty": True}),  # on a tag, dirty
        ("0.1.0", None, None),  # built without git (a tarball): no commit to claim
    ],
)
def test_the_stamp_setuptools_scm_writes_reads_as_commit_and_dirty(version, commit, expected) -> None:
    stamp = parse_build_stamp(version, commit)
    if expected is None:
        assert stamp is None
    else:
        assert stamp is not None and expected.items() <= stamp.items()


def _git(folder: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(folder), "-c", "user.name=t", "-c", "user.email=t@t", *args],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()


def test_run_json_holds_the_commit_and_the_content_hashes_of_protocol_and_bench(tmp_path: Path, capsys) -> None:
    protocol, bench = tmp_path / "quick.toml", tmp_path / "bench.toml"
    protocol.write_text(QUICK)
    bench.write_text(BENCH)
    out = tmp_path / "run"
    assert main(["run", str(protocol), "--bench", str(bench), "--out", str(out)]) == 0
    capsys.readouterr()
    info = json.loads((out / "run.json").read_text())
    assert info["protocol"]["sha256"] == hashlib.sha256(protocol.read_bytes()).hexdigest()
    assert info["bench"]["sha256"] == hashlib.sha256(bench.read_bytes()).hexdigest()
    try:
        head = _git(ROOT, "rev-parse", "HEAD")
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("the tests do not run from a git checkout")
    # From this checkout (PYTHONPATH=src, an editable install) git's; from `pip install .`
    # (CI installs the clone so) the build's stamp of the same commit.
    assert info["git"] is not None and info["git"]["from"] in {"checkout", "build"}
    assert head.startswith(info["git"]["commit"]) and len(info["git"]["commit"]) >= 7


def _can_build() -> str | None:
    """Why a wheel cannot be built here without build isolation, or None (the test extra installs both)."""
    if importlib.util.find_spec("setuptools_scm") is None:
        return "setuptools-scm is not installed (pip install '.[test]' installs it)"
    major = int(metadata.version("setuptools").split(".")[0])
    return None if major >= 68 else f"setuptools {major} is older than the 68 the build asks for"


def _build_and_unpack(tree: Path, where: Path) -> Path:
    dist = where / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(dist), str(tree)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = dist.glob("dea_bench-*.whl")
    unpacked = where / "site"
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(unpacked)
    return unpacked


def _code_commit_of(site: Path, cwd: Path) -> dict | None:
    env = {**os.environ, "PYTHONPATH": str(site)}
    code = "import json; from dea_bench.run.provenance import code_commit; print(json.dumps(code_commit()))"
    result = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, check=True)
    return json.loads(result.stdout)


@pytest.mark.skipif(_can_build() is not None, reason=str(_can_build()))
def test_a_built_package_names_its_commit_and_a_tarball_still_builds(tmp_path: Path) -> None:
    tree = tmp_path / "tree"
    tree.mkdir()
    shutil.copy(ROOT / "pyproject.toml", tree)
    shutil.copy(ROOT / "README.md", tree)
    shutil.copytree(ROOT / "src", tree / "src", ignore=shutil.ignore_patterns("__pycache__", "_build_stamp.py"))
    _git(tree, "init", "-q")
    _git(tree, "add", "-A")
    _git(tree, "commit", "-qm", "x")
    head = _git(tree, "rev-parse", "HEAD")

    site = _build_and_unpack(tree, tmp_path / "with-git")
    stamp = _code_commit_of(site, cwd=tmp_path)  # an installed copy: no checkout around it
    assert stamp is not None and stamp["from"] == "build" and stamp["dirty"] is False
    assert head.startswith(stamp["commit"]) and len(stamp["commit"]) >= 7

    # Through the CLI, as after `pip install .`: run.json's "git" is the stamp.
    (tmp_path / "quick.toml").write_text(QUICK)
    env = {**os.environ, "PYTHONPATH": str(site)}
    subprocess.run(
        [sys.executable, "-m", "dea_bench", "run", "quick.toml", "--out", "run"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        check=True,
        timeout=120,
    )
    assert json.loads((tmp_path / "run" / "run.json").read_text())["git"] == stamp

    # A source tarball has no .git: it still builds, as version 0.1.0 with no commit claimed.
    shutil.rmtree(tree / ".git")
    (tree / "src" / "dea_bench" / "_build_stamp.py").unlink()
    site = _build_and_unpack(tree, tmp_path / "without-git")
    assert "version = '0.1.0'" in (site / "dea_bench" / "_build_stamp.py").read_text()
    assert _code_commit_of(site, cwd=tmp_path) is None
