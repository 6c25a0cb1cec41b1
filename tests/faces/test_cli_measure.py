"""`dea-bench measure`: JSON per image, the profile, the reference, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from dea_bench.cli import main
from dea_bench.simulators.scene import render_side_view

RADIUS_M = 16e-3
MPP = 2 * RADIUS_M / 600


def _write(path: Path, apex_m: float, seed: int = 0) -> Path:
    r = np.linspace(0.0, RADIUS_M, 300)
    if apex_m > 0:
        sphere = (RADIUS_M**2 + apex_m**2) / (2 * apex_m)
        d = np.sqrt(sphere**2 - r**2) - (sphere - apex_m)
    else:
        d = np.zeros_like(r)
    image = render_side_view(r, d, pipe_radius_m=RADIUS_M, metres_per_pixel=MPP, rng=np.random.default_rng(seed))
    cv2.imwrite(str(path), image)
    return path


@pytest.fixture()
def frames(tmp_path: Path) -> dict[str, Path]:
    return {
        "dome": _write(tmp_path / "dome.png", 7e-3),
        "dome2": _write(tmp_path / "dome2.png", 9e-3, seed=1),
        "flat": _write(tmp_path / "flat.png", 0.0),
    }


def test_one_image_prints_one_json_object(frames, capsys) -> None:
    assert main(["measure", str(frames["dome"]), "--pipe-radius", "16mm", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert isinstance(out, dict)
    for key in ("apex_deflection_m", "apex_uncertainty_m", "quality", "metres_per_pixel", "apex_px"):
        assert key in out
    assert out["quality"] == "ok"
    assert out["apex_deflection_m"] == pytest.approx(7e-3, rel=5e-3)
    assert out["metres_per_pixel"] == pytest.approx(MPP, rel=5e-3)
    assert "radius_m" not in out


def test_several_images_print_a_list_with_profiles(frames, capsys) -> None:
    argv = ["measure", str(frames["dome"]), str(frames["dome2"]), "--pipe-radius", "16 mm", "--profile", "9", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert [item["image"] for item in out] == [str(frames["dome"]), str(frames["dome2"])]
    assert out[1]["apex_deflection_m"] == pytest.approx(9e-3, rel=5e-3)
    for item in out:
        assert len(item["radius_m"]) == len(item["deflection_m"]) == 9
        assert item["deflection_m"][0] == pytest.approx(item["apex_deflection_m"], rel=5e-3)


def test_given_scale_and_reference_frame(frames, capsys) -> None:
    dome = str(frames["dome"])
    assert main(["measure", dome, "--pipe-radius", "16mm", "--metres-per-pixel", str(1.02 * MPP), "--json"]) == 0
    given = json.loads(capsys.readouterr().out)
    assert given["scale_source"] == "given" and given["apex_deflection_m"] == pytest.approx(1.02 * 7e-3, rel=5e-3)
    assert main(["measure", dome, "--pipe-radius", "16mm", "--reference", str(frames["flat"]), "--json"]) == 0
    referenced = json.loads(capsys.readouterr().out)
    assert referenced["quality"] == "ok" and referenced["scale_source"] == "pipe"
    assert referenced["apex_deflection_m"] == pytest.approx(7e-3, rel=5e-3)


def test_flat_membrane_reports_no_dome_and_zero(frames, capsys) -> None:
    assert main(["measure", str(frames["flat"]), "--pipe-radius", "16mm", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["quality"] == "no_dome" and out["apex_deflection_m"] == 0.0


def test_table_output_names_each_image(frames, capsys) -> None:
    assert main(["measure", str(frames["dome"]), "--pipe-radius", "16mm"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(str(frames["dome"])) and "mm" in line and "ok" in line


def test_an_unmeasurable_frame_is_a_result_with_its_flag_and_exit_0(tmp_path: Path, frames, capsys) -> None:
    black = tmp_path / "black.png"
    cv2.imwrite(str(black), np.zeros((480, 640), np.uint8))
    assert main(["measure", str(black), str(frames["dome"]), "--pipe-radius", "16mm", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out[0]["quality"] == "dark" and out[0]["apex_deflection_m"] is None and out[0]["detail"]
    assert out[1]["quality"] == "ok"


@pytest.mark.parametrize("content", [None, b"not an image at all"], ids=["missing", "garbage"])
def test_unreadable_file_exits_2_with_one_line(tmp_path: Path, frames, capsys, content) -> None:
    bad = tmp_path / "bad.png"
    if content is not None:
        bad.write_bytes(content)
    argv = ["measure", str(frames["dome"]), str(bad), "--pipe-radius", "16mm", "--json"]
    if content is None:  # a missing file is refused while the command line is parsed
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 2
    else:
        assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing is printed before every file has been read
    assert str(bad) in captured.err and captured.err.count("\n") == 1


@pytest.mark.parametrize(
    "argv",
    [
        ["--pipe-radius", "16kPa"],
        ["--pipe-radius=-3mm"],
        ["--pipe-radius", "16mm", "--metres-per-pixel", "0"],
        ["--pipe-radius", "16mm", "--profile", "-2"],
    ],
)
def test_bad_values_exit_2(frames, capsys, argv) -> None:
    assert main(["measure", str(frames["dome"]), *argv]) == 2
    assert "error" in capsys.readouterr().err


def test_a_blank_reference_exits_2(tmp_path: Path, frames, capsys) -> None:
    black = tmp_path / "black.png"
    cv2.imwrite(str(black), np.zeros((480, 640), np.uint8))
    assert main(["measure", str(frames["dome"]), "--pipe-radius", "16mm", "--reference", str(black)]) == 2
    assert "reference" in capsys.readouterr().err


@pytest.mark.parametrize(
    "content, why",
    [(b"", "empty"), (b"\x89PNG\r\n\x1a\n broken", "not a readable image")],
    ids=["empty file", "broken png"],
)
def test_empty_and_broken_files_exit_2_naming_the_file(tmp_path: Path, content: bytes, why: str, capsys) -> None:
    bad = tmp_path / "frame.png"
    bad.write_bytes(content)
    assert main(["measure", str(bad), "--pipe-radius", "16mm"]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and why in err


def test_a_1x1_image_exits_2_naming_the_file(tmp_path: Path, capsys) -> None:
    tiny = tmp_path / "tiny.png"
    cv2.imwrite(str(tiny), np.zeros((1, 1), np.uint8))
    assert main(["measure", str(tiny), "--pipe-radius", "16mm"]) == 2
    err = capsys.readouterr().err
    assert str(tiny) in err and "1x1" in err


def test_overlay_of_one_image_and_of_several(tmp_path: Path, frames, capsys) -> None:
    out = tmp_path / "dome-overlay.png"
    assert main(["measure", str(frames["dome"]), "--pipe-radius", "16mm", "--overlay", str(out)]) == 0
    drawn, original = cv2.imread(str(out)), cv2.imread(str(frames["dome"]))
    assert drawn.shape == original.shape and np.any(drawn != original)
    folder = tmp_path / "overlays"
    argv = ["measure", str(frames["dome"]), str(frames["flat"]), "--pipe-radius", "16mm", "--overlay", str(folder)]
    assert main(argv) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["dome-overlay.png", "flat-overlay.png"]


def test_hints_from_the_options_and_from_a_bench_file(tmp_path: Path, frames, capsys) -> None:
    argv = ["measure", str(frames["dome"]), "--pipe-radius", "16mm", "--json"]
    assert main([*argv, "--rim-row", "691.2", "--tilt", "0"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rim_source"] == "given" and out["rim_row_px"] == pytest.approx(691.2)
    bench = tmp_path / "bench.toml"
    bench.write_text('[camera]\nroi_px = [100, 100, 1200, 900]\nmetres_per_pixel = "53.3um"\n[simulation]\n')
    assert main([*argv, "--bench", str(bench)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scale_source"] == "given" and out["metres_per_pixel"] == pytest.approx(53.3e-6)
    assert main([*argv, "--tilt", "0.01"]) == 2
    assert "--rim-row" in capsys.readouterr().err
    assert main([*argv, "--roi", "1,2,3"]) == 2


def test_the_bench_files_lens_corrects_the_frames(tmp_path, capsys) -> None:
    import math

    from dea_bench.benchmarks.scenegen import make_stage, random_view

    rng = np.random.default_rng(2)
    view = random_view(rng, (1280, 960), camera="pinhole", k1=-0.09, centre_col=0.65)
    image, truth = make_stage(view, rng).frame(rng)
    frame = tmp_path / "frame.png"
    cv2.imwrite(str(frame), image)
    bench = tmp_path / "bench.toml"
    half_diagonal = math.hypot(640.0, 480.0)  # scenegen's lens, in OpenCV's model
    bench.write_text(f"[camera]\nwidth = 1280\nheight = 960\nfx_px = {half_diagonal}\nk1 = -0.09\n[simulation]\n")
    radius = f"{view.pipe_radius_m * 1e3:g}mm"
    results = []
    for extra in ([], ["--bench", str(bench), "--overlay", str(tmp_path / "overlay.png")]):
        assert main(["measure", str(frame), "--pipe-radius", radius, "--json", *extra]) == 0
        results.append(json.loads(capsys.readouterr().out))
    plain, corrected = results
    assert corrected["quality"] == "ok", corrected["detail"]
    error_px = abs(corrected["apex_deflection_m"] - truth.apex_m) / truth.metres_per_pixel
    assert error_px < 0.5
    # Without the lens, the walls bend: flagged, or measured again for the lens they give
    # (vision/lens_estimate.py), which the result says, and then right too.
    if plain["quality"] == "ok":
        assert "lens estimated from the pipe's" in plain["detail"], plain["detail"]
        assert abs(plain["apex_deflection_m"] - truth.apex_m) / truth.metres_per_pixel < 2.0
    assert cv2.imread(str(tmp_path / "overlay.png")).shape == (960, 1280, 3)
