"""The benchmarks' protocol and bench ship with the package, so an installed copy runs them from any folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from dea_bench.benchmarks.runner import PROTOCOL_FILE, packaged_protocol

pytestmark = pytest.mark.e2e  # the command line or whole dry runs (conftest.py: MARKERS)

REPO = Path(__file__).resolve().parents[2]


def test_the_shipped_protocol_is_the_one_in_protocols() -> None:
    # One protocol, two places: the package needs its own copy; this keeps them one.
    shipped = REPO / "src" / "dea_bench" / "data" / PROTOCOL_FILE
    assert shipped.read_bytes() == (REPO / "protocols" / PROTOCOL_FILE).read_bytes()


def test_the_benchmark_loads_its_protocol_from_the_package_not_the_working_folder(
    tmp_path: Path, monkeypatch: object
) -> None:
    monkeypatch.chdir(tmp_path)  # type: ignore[attr-defined]
    with packaged_protocol() as protocol:
        assert protocol.name == "paper-fig7-voltage-sweep" and len(protocol.steps()) == 31
        assert protocol.path.is_file() and "dea_bench" in protocol.path.parts


def test_the_shipped_bench_is_the_one_in_benches() -> None:
    # the fidelity benchmark's dry run: the same one-in-two-places rule as the protocol
    from dea_bench.benchmarks.fidelity import DRY_RUN_BENCH_FILE, packaged_bench

    shipped = REPO / "src" / "dea_bench" / "data" / DRY_RUN_BENCH_FILE
    assert shipped.read_bytes() == (REPO / "benches" / "simulated.toml").read_bytes()
    with packaged_bench() as path:
        assert path.read_bytes() == shipped.read_bytes()


def test_a_dry_run_after_the_benchmarks_imports_loads_nothing_more(tmp_path: Path) -> None:
    """The runner benchmark times the imports a dry run needs apart from the run (once per
    process): after `import_run_modules` a dry run (here of 3 steps) must import no module of
    the project, its drivers' libraries or the numerics, or the run's wall time would hide some."""
    import subprocess
    import sys

    protocol = tmp_path / "short.toml"
    text = (REPO / "protocols" / PROTOCOL_FILE).read_text()
    protocol.write_text(text.replace('stop = "3kV"', 'stop = "0.2kV"'))
    script = f"""
import sys
from pathlib import Path
from dea_bench.benchmarks.runner import dry_run, import_run_modules
from dea_bench.protocols.balloon.protocol import load_protocol
import_run_modules()
protocol = load_protocol(Path({str(protocol)!r}))
before = set(sys.modules)
figures = dry_run(protocol, Path({str(tmp_path / "run")!r}))
assert figures["status"] == "completed" and figures["steps"] == 3, figures
roots = ("dea_bench", "pyvisa", "pyvisa_py", "serial", "scipy", "numpy", "cv2", "pydantic")
print(sorted(m for m in set(sys.modules) - before if m.split(".")[0] in roots))
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"


def test_a_fresh_process_s_dry_run_prints_its_timings_as_one_json_line(tmp_path: Path) -> None:
    """The runner benchmark's headline is the fastest of three first runs in fresh processes;
    each child (`python -m dea_bench.benchmarks.runner`) prints its run's figures on one line."""
    import json
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "dea_bench.benchmarks.runner"], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout.strip().splitlines()[-1])
    assert figures["status"] == "completed" and figures["steps"] == 31
    assert figures["speedup"] == figures["bench_s"] / figures["wall_s"] > 1.0
    assert figures["imports_s"] > 0.0 and figures["speedup_with_imports"] < figures["speedup"]
