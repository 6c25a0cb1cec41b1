"""`dea-bench calibrate-camera`: the lens recovered from checkerboards drawn through a known one,
the [camera] lines it prints (which the bench file takes back), and its refusals."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from boards import board_views
from dea_bench.cli import main
from dea_bench.core.lens import Lens

# A 640 x 480 camera with a barrel lens, its principal point off the centre, a little decentring.
TRUE = Lens(700.0, 702.0, 322.4, 238.7, k1=-0.28, k2=0.09, p1=0.0012, p2=-0.0008)
PATTERN = (9, 6)


@pytest.fixture(scope="module")
def boards(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("boards")
    paths = []
    for index, image in enumerate(board_views(TRUE, (640, 480), PATTERN, 0.02, 10, seed=1)):
        path = folder / f"board_{index:02d}.png"
        cv2.imwrite(str(path), image)
        paths.append(path)
    return paths


def _calibrate(paths: list[Path], *options: str) -> list[str]:
    return ["calibrate-camera", *map(str, paths), "--board", "9x6", "--square", "20mm", *options]


def _displacement(lens: Lens, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x, y = lens.undistort(u, v)
    return x - u, y - v


def test_the_recovered_coefficients_are_the_lenses(boards, capsys) -> None:
    assert main(_calibrate(boards, "--fix-k3", "--json")) == 0
    fit = json.loads(capsys.readouterr().out)
    camera = fit["camera"]
    assert (camera["width"], camera["height"]) == (640, 480)
    assert fit["rms_px"] < 0.2 and all(found["board_found"] for found in fit["images"])
    assert camera["fx_px"] == pytest.approx(TRUE.fx_px, rel=2e-3)
    assert camera["fy_px"] == pytest.approx(TRUE.fy_px, rel=2e-3)
    assert camera["cx_px"] == pytest.approx(TRUE.cx_px, abs=2.0)
    assert camera["cy_px"] == pytest.approx(TRUE.cy_px, abs=2.0)
    assert camera["k1"] == pytest.approx(TRUE.k1, abs=0.005)
    assert camera["k2"] == pytest.approx(TRUE.k2, abs=0.02)
    assert camera["p1"] == pytest.approx(TRUE.p1, abs=3e-4)
    assert camera["p2"] == pytest.approx(TRUE.p2, abs=3e-4)
    assert camera["k3"] == 0.0
    assert all(0.2 < d < 0.6 for d in fit["board_distance_m"])


def test_the_printed_camera_lines_are_a_bench_files_and_correct_as_the_true_lens(boards, capsys, tmp_path) -> None:
    assert main(_calibrate(boards)) == 0  # k3 fitted too
    out = capsys.readouterr().out
    assert "[camera]" in out and "# reprojection error: rms" in out
    bench = tmp_path / "bench.toml"
    bench.write_text(out + "\n[simulation]\n")
    from dea_bench.bench.config import load_bench

    lens = load_bench(bench).camera.lens(640, 480)
    assert lens is not None
    # Where the boards were (the middle 80 % of the frame), the fitted lens moves every pixel
    # as the true one does: the correction is the same to a fraction of a pixel.
    v, u = np.mgrid[48:432:8, 64:576:8].astype(np.float64)
    fitted = _displacement(lens, u.ravel(), v.ravel())
    truth = _displacement(TRUE, u.ravel(), v.ravel())
    assert float(np.max(np.hypot(*truth))) > 20.0
    assert float(np.max(np.hypot(fitted[0] - truth[0], fitted[1] - truth[1]))) < 0.6


def test_an_image_without_the_board_is_left_out_with_a_warning(boards, tmp_path, capsys, caplog) -> None:
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((480, 640), 128, np.uint8))
    assert main(_calibrate([*boards[:5], blank], "--fix-k3")) == 0
    assert "5 of 6 images" in capsys.readouterr().out
    assert any("blank.png: the 9x6 board was not found" in record.getMessage() for record in caplog.records)


def test_too_few_views_fail(boards, capsys) -> None:
    assert main(_calibrate(boards[:2])) == 1
    assert "found in 2 of 2 images: need at least 3 views" in capsys.readouterr().err
    assert main(["calibrate-camera", *map(str, boards[:4]), "--board", "8x6", "--square", "20mm"]) == 1
    assert "found in 0 of 4 images" in capsys.readouterr().err


@pytest.mark.parametrize(
    "options, says",
    [
        (["--board", "9", "--square", "20mm"], "--board '9': the inner corners as COLSxROWS"),
        (["--board", "1x6", "--square", "20mm"], "--board 1x6: each side must have 2 to 100"),
        (["--board", "9x6", "--square", "20"], "a bare number has no unit"),
        (["--board", "9x6", "--square", "5m"], "--square 5m: must be between 0.1 mm and 1 m"),
    ],
)
def test_a_bad_board_or_square_exits_2_naming_it(boards, capsys, options, says) -> None:
    assert main(["calibrate-camera", str(boards[0]), *options]) == 2
    captured = capsys.readouterr()
    assert says in captured.err and captured.out == ""


def test_images_of_another_size_exit_2(boards, tmp_path, capsys) -> None:
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.resize(cv2.imread(str(boards[0])), (320, 240)))
    assert main(_calibrate([boards[0], small])) == 2
    assert "small.png: 320x240 px, the first image is 640x480" in capsys.readouterr().err
