import cv2
import numpy as np
import pytest

from dea_bench.core.clock import VirtualClock
from dea_bench.core.errors import InstrumentError
from dea_bench.drivers.camera import OpenCVCamera, ReplayCamera, as_frame_image, open_camera


def write_pngs(folder, count: int, gray: bool = True) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    images = []
    # Written out of order: the replay must sort by name, not by creation.
    for i in reversed(range(count)):
        shape = (24, 32) if gray else (24, 32, 3)
        image = rng.integers(0, 256, size=shape, dtype=np.uint8)
        assert cv2.imwrite(str(folder / f"frame_{i:03d}.png"), image)
        images.insert(0, image)
    (folder / "notes.txt").write_text("not an image")
    return images


def test_replay_folder_in_sorted_order_with_clock_timestamps(tmp_path):
    images = write_pngs(tmp_path, 3)
    clock = VirtualClock(start_s=10.0)
    camera = ReplayCamera(tmp_path, clock)
    frames = []
    for _ in images:
        frames.append(camera.grab())
        clock.sleep(0.25)
    for i, (frame, image) in enumerate(zip(frames, images)):
        assert frame.index == i
        assert frame.timestamp_s == pytest.approx(10.0 + 0.25 * i)
        np.testing.assert_array_equal(frame.image, image)  # PNG is lossless
    with pytest.raises(InstrumentError, match="replay ended after 3"):
        camera.grab()
    camera.make_safe()
    camera.close()
    camera.close()
    with pytest.raises(InstrumentError, match="closed"):
        camera.grab()


def test_replay_keeps_colour_and_loops(tmp_path):
    images = write_pngs(tmp_path, 2, gray=False)
    camera = ReplayCamera(tmp_path, VirtualClock(), loop=True)
    grabbed = [camera.grab() for _ in range(3)]
    np.testing.assert_array_equal(grabbed[2].image, images[0])
    assert grabbed[2].index == 2 and grabbed[0].image.shape == (24, 32, 3)


def test_replay_of_an_empty_folder_or_missing_path_is_refused(tmp_path):
    with pytest.raises(InstrumentError, match="no images"):
        ReplayCamera(tmp_path, VirtualClock())
    with pytest.raises(InstrumentError, match="no such"):
        ReplayCamera(tmp_path / "missing", VirtualClock())


def test_replay_of_an_unreadable_image_is_an_error(tmp_path):
    (tmp_path / "broken.png").write_bytes(b"not a png")
    camera = ReplayCamera(tmp_path, VirtualClock())
    with pytest.raises(InstrumentError, match="broken.png"):
        camera.grab()


def _write_video(path, count: int) -> bool:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (32, 24))
    if not writer.isOpened():
        return False
    for i in range(count):
        writer.write(np.full((24, 32, 3), 40 * i, dtype=np.uint8))
    writer.release()
    return True


def test_replay_of_a_video_file(tmp_path):
    path = tmp_path / "run.avi"
    if not _write_video(path, 4):
        pytest.skip("this OpenCV build cannot write MJPG video")
    camera = ReplayCamera(path, VirtualClock())
    means = [camera.grab().image.mean() for _ in range(4)]
    assert means == sorted(means) and means[-1] > means[0] + 60  # the frames came in order
    with pytest.raises(InstrumentError, match="replay ended after 4"):
        camera.grab()
    camera.close()


def test_opencv_camera_reads_a_url_and_fails_clearly_at_the_end(tmp_path):
    path = tmp_path / "stream.avi"
    if not _write_video(path, 2):
        pytest.skip("this OpenCV build cannot write MJPG video")
    camera = OpenCVCamera(str(path), VirtualClock())
    assert camera.grab().index == 0 and camera.grab().index == 1
    with pytest.raises(InstrumentError, match="could not be read"):
        camera.grab()
    camera.close()


def test_opencv_camera_that_cannot_open_is_an_error(tmp_path):
    with pytest.raises(InstrumentError, match="cannot be opened"):
        OpenCVCamera(str(tmp_path / "no-such-stream.avi"), VirtualClock())


def test_open_camera_replays_an_existing_folder(tmp_path):
    write_pngs(tmp_path, 1)
    assert isinstance(open_camera(str(tmp_path), VirtualClock()), ReplayCamera)


def test_frame_images_must_be_8_bit_gray_or_bgr():
    bgra = np.zeros((4, 4, 4), dtype=np.uint8)
    assert as_frame_image(bgra, "x").shape == (4, 4, 3)
    with pytest.raises(InstrumentError):
        as_frame_image(np.zeros((4, 4), dtype=np.uint16), "x")
    with pytest.raises(InstrumentError):
        as_frame_image(None, "x")
