"""The benchmarks' protocol and bench ship with the package, so an installed copy runs them from any folder."""

from __future__ import annotations

from pathlib import Path

from dea_bench.benchmarks.runner import PROTOCOL_FILE, packaged_protocol

REPO = Path(__file__).resolve().parents[1]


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
