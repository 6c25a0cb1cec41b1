"""The runner benchmark's protocol ships with the package, so an installed copy runs it from any folder."""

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
