"""The camera backend on a real video file written with cv2.VideoWriter."""

from __future__ import annotations

import numpy as np
import pytest

from movgrasp.errors import ConfigError, HardwareError
from movgrasp.robot.camera import Camera, CameraConfig


def test_frames_are_cropped_resized_and_rgb(video_file):
    with Camera(CameraConfig(source=str(video_file))) as cam:
        image = cam.read()
    assert image.shape == (64, 128, 3) and image.dtype == np.uint8
    # Left half red, right half blue in RGB order (the twin's and the raw log's order).
    left, right = image[32, 10].astype(int), image[32, 120].astype(int)
    assert left[0] > 200 and left[2] < 50
    assert right[2] > 200 and right[0] < 50


def test_explicit_crop_selects_the_window(video_file):
    # A window inside the right (blue) half only.
    with Camera(CameraConfig(source=str(video_file), crop=[20, 90, 40, 60])) as cam:
        image = cam.read().astype(int)
    assert (image[..., 2] > 200).all() and (image[..., 0] < 60).all()


def test_a_file_that_runs_dry_gives_a_one_line_error(video_file):
    cam = Camera(CameraConfig(source=str(video_file), timeout_s=0.2))
    cam.connect()
    for _ in range(12):
        cam.read()
    with pytest.raises(HardwareError, match=r"gave no frame within 0.2 s \(end of file\)") as err:
        cam.read()
    assert "\n" not in str(err.value)
    cam.disconnect()


def test_loop_file_replays(video_file):
    with Camera(CameraConfig(source=str(video_file), loop_file=True)) as cam:
        frames = [cam.read() for _ in range(15)]
    assert len(frames) == 15


def test_background_reader_on_a_file(video_file):
    # The reader thread decodes the first frame; on a busy machine that can take a while.
    with Camera(CameraConfig(source=str(video_file), background=True, loop_file=True, timeout_s=30.0)) as cam:
        assert cam.read().shape == (64, 128, 3)


def test_missing_sources_are_named(tmp_path):
    with pytest.raises(HardwareError, match=r"camera .*nothing.avi cannot be opened: no such file"):
        Camera(CameraConfig(source=str(tmp_path / "nothing.avi"))).connect()
    not_video = tmp_path / "notes.avi"
    not_video.write_text("not a video")
    with pytest.raises(HardwareError, match="notes.avi"):
        cam = Camera(CameraConfig(source=str(not_video), timeout_s=0.1))
        cam.connect()
        cam.read()


def test_crop_is_validated():
    with pytest.raises(ConfigError, match=r"camera.crop"):
        CameraConfig(crop=[0, 0, 10])
