"""Cameras: the paced looping video-file stand-in, OpenCV device checks, the stall detector."""
from __future__ import annotations

import time

import numpy as np
import pytest

from miccheck_data.reader import decode_jpeg
from recorders.camera import NS, CameraError, OpenCVCamera, StallDetector, VideoFileCamera
from recorders.standins import make_test_video


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    return make_test_video(tmp_path_factory.mktemp("video") / "ten.avi", width=160, height=120, fps=30, seconds=10 / 30)


def test_video_file_camera_is_paced_and_loops(video):
    cam = VideoFileCamera(video, fps=30)
    assert (cam.width, cam.height, cam.file_frames) == (160, 120, 10)
    cam.start()
    try:
        time.sleep(1.5)
        t_flash = cam.next_slot_ns(time.monotonic_ns() + 100_000_000)
        cam.flash_at(t_flash)
        time.sleep(0.3)
        frames = cam.drain()
        latest = cam.latest()
    finally:
        cam.stop()
    # 1.8 s at 30 fps: never faster than the frame rate; a loaded machine may deliver a few less.
    assert 54 - 14 <= len(frames) <= 54 + 2
    assert cam.loops >= 3  # a 10-frame file played for 1.8 s
    dt = np.diff([f.time_ns for f in frames]) / 1e6
    assert np.median(dt) == pytest.approx(1000 / 30, abs=1.0)
    assert dt.min() > 0
    assert latest.rgb.shape == (120, 160, 3) and latest.rgb.dtype == np.uint8
    imgs = [decode_jpeg(f.jpeg) for f in frames]
    assert all(i.shape == (120, 160, 3) for i in imgs)
    bright = [f for f, i in zip(frames, imgs) if i.mean() > 240]
    assert len(bright) == 1
    assert 0 <= bright[0].time_ns - t_flash < 5_000_000
    # Frames of consecutive loops repeat the file's content.
    assert np.abs(imgs[0].astype(int) - imgs[10].astype(int)).mean() < 3


def test_camera_stall_stops_frames_and_is_detected(video):
    cam = VideoFileCamera(video, fps=30).start()
    det = StallDetector(300_000_000)
    try:
        time.sleep(0.4)
        assert det.update(time.monotonic_ns(), cam.last_frame_ns) is None
        n_before = cam.delivered
        cam.stall()
        time.sleep(0.5)
        assert cam.delivered <= n_before + 1
        assert det.update(time.monotonic_ns(), cam.last_frame_ns) == "stalled"
        assert det.update(time.monotonic_ns(), cam.last_frame_ns) is None  # reported once
        cam.resume()
        time.sleep(0.2)
        assert det.update(time.monotonic_ns(), cam.last_frame_ns) == "resumed"
    finally:
        cam.stop()
    assert det.stalls == 1


def test_stall_detector_logic():
    det = StallDetector(100, started_ns=0)
    assert det.update(50, None) is None
    assert det.update(101, None) == "stalled"  # nothing ever arrived
    assert det.update(150, 140) == "resumed"
    assert det.update(200, 180) is None
    assert det.update(280, 180) is None
    assert det.update(281, 180) == "stalled"
    assert det.stalls == 2


def test_missing_camera_device_is_a_clear_error():
    with pytest.raises(CameraError, match="cannot open"):
        OpenCVCamera("/dev/video99").start()


class FakeCapture:
    """cv2.VideoCapture stand-in that ignores requested sizes (as many cheap cameras do)."""

    def __init__(self, device, backend=None, size=(1280, 720), fps=30.0):
        self.size, self.fps, self.props = size, fps, {}

    def isOpened(self):
        return True

    def set(self, prop, value):
        self.props[prop] = value
        return True

    def get(self, prop):
        import cv2

        return {cv2.CAP_PROP_FRAME_WIDTH: self.size[0], cv2.CAP_PROP_FRAME_HEIGHT: self.size[1],
                cv2.CAP_PROP_FPS: self.fps}.get(prop, 0.0)

    def read(self):
        time.sleep(1 / self.fps)
        return True, np.zeros((self.size[1], self.size[0], 3), np.uint8)

    def release(self):
        pass


def test_camera_that_ignores_the_requested_mode_is_refused():
    with pytest.raises(CameraError, match=r"1280x720 instead of the requested 640x480"):
        OpenCVCamera(0, width=640, height=480, capture_factory=FakeCapture).start()
    with pytest.raises(CameraError, match=r"15 fps instead of the requested 30 fps"):
        OpenCVCamera(0, width=1280, height=720,
                     capture_factory=lambda d, b=None: FakeCapture(d, b, fps=15.0)).start()


def test_opencv_camera_thread_stamps_and_encodes():
    import cv2

    made = []

    def factory(device, backend=None):
        made.append(FakeCapture(device, backend, size=(320, 240)))
        return made[-1]

    cam = OpenCVCamera(0, width=320, height=240, latency_s=0.005, capture_factory=factory).start()
    try:
        time.sleep(0.4)
        t_now = time.monotonic_ns()
        frames = cam.drain()
    finally:
        cam.stop()
    assert made[0].props[cv2.CAP_PROP_BUFFERSIZE] == 1
    assert len(frames) >= 5
    assert all(f.time_ns < t_now - 5_000_000 + 1 for f in frames)
    assert decode_jpeg(frames[0].jpeg).shape == (240, 320, 3)
    assert (np.diff([f.time_ns for f in frames]) > 0).all()
    assert cam.spec.width == 320 and cam.spec.encoding == "jpeg"
    assert NS // cam.period_ns == 30
