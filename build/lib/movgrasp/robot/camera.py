"""The camera over the belt, on OpenCV ``VideoCapture`` (paper Sec. IV-A: 64x128 RGB input).

``source`` is a device index (``0`` -> ``/dev/video0``), a device path, a video file or
a stream URL. Each frame is cropped to ``crop`` (``[top, left, height, width]`` in
source pixels; ``null`` -> the largest centred window of the training aspect ratio),
resized to ``height x width`` with area interpolation and converted from OpenCV's BGR
to RGB -- the channel order of the twin's renderer and of the raw log.

Live sources are read by a background thread that keeps only the newest frame, so a
10 Hz loop never sees frames queued in the driver's buffer; files are read in order.
A source that gives no frame within ``timeout_s`` raises
:class:`movgrasp.errors.HardwareError`.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from movgrasp.errors import ConfigError, HardwareError
from movgrasp.vocabulary import IMAGE_SHAPE


@dataclass
class CameraConfig:
    """conf/robot/hardware.yaml: ``camera``."""

    source: int | str = 0                  # device index, device path, video file or stream URL
    crop: Sequence[int] | None = None      # [top, left, height, width] in source pixels; null = centred
    height: int = IMAGE_SHAPE[0]           # training image size (paper: 64 x 128)
    width: int = IMAGE_SHAPE[1]
    timeout_s: float = 2.0                 # longest wait for a frame before HardwareError
    warmup_frames: int = 5                 # frames dropped after opening (auto exposure settles)
    background: bool | None = None         # newest-frame reader thread; null = on for live sources
    loop_file: bool = False                # a video file restarts at its end instead of running dry

    def __post_init__(self) -> None:
        if isinstance(self.source, str) and self.source.strip().lstrip("-").isdigit():
            self.source = int(self.source)
        if self.crop is not None:
            self.crop = tuple(int(v) for v in self.crop)
            if len(self.crop) != 4 or self.crop[0] < 0 or self.crop[1] < 0 or self.crop[2] <= 0 or self.crop[3] <= 0:
                raise ConfigError(f"camera.crop must be [top, left, height, width] with positive size, got {list(self.crop)}")
        if self.height <= 0 or self.width <= 0:
            raise ConfigError(f"camera.height and camera.width must be positive, got {self.height} x {self.width}")
        if self.timeout_s <= 0 or self.warmup_frames < 0:
            raise ConfigError("camera.timeout_s must be > 0 and camera.warmup_frames >= 0")

    @property
    def is_file(self) -> bool:
        return isinstance(self.source, str) and os.path.isfile(self.source)


def _cv2():
    import cv2

    return cv2


class Camera:
    """One camera; ``read()`` returns uint8 [height, width, 3] RGB."""

    def __init__(self, config: CameraConfig) -> None:
        self.config = config
        self._cap = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._frame: np.ndarray | None = None
        self._frame_id = 0
        self._read_id = 0
        self._cond = threading.Condition()
        self.frames_read = 0

    @property
    def is_connected(self) -> bool:
        return self._cap is not None

    def _what(self) -> str:
        src = self.config.source
        return f"camera {src}" + (f" (/dev/video{src})" if isinstance(src, int) else "")

    def _hint(self) -> str:
        if self.config.is_file:
            return "check that the file is a readable video and, to replay it, set camera.loop_file"
        if isinstance(self.config.source, str) and not self.config.source.startswith("/dev/") and "://" not in self.config.source:
            return f"no such file or device; check camera.source in conf/robot/hardware.yaml"
        return ("check that it is plugged in, that no other program uses it, that your user may open it "
                "(the 'video' group), and camera.source in conf/robot/hardware.yaml")

    def connect(self) -> None:
        if self._cap is not None:
            return
        cv2 = _cv2()
        cap = cv2.VideoCapture(self.config.source)
        if not cap.isOpened():
            cap.release()
            raise HardwareError(f"{self._what()} cannot be opened: {self._hint()}")
        self._cap = cap
        try:
            for _ in range(self.config.warmup_frames if not self.config.is_file else 0):
                self._grab()
            background = self.config.background
            if background is None:
                background = not self.config.is_file
            if background:
                self._stop.clear()
                self._thread = threading.Thread(target=self._reader, name="camera-reader", daemon=True)
                self._thread.start()
        except BaseException:
            self.disconnect()
            raise

    def disconnect(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.config.timeout_s + 1.0)
            self._thread = None
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def __enter__(self) -> "Camera":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()

    def _grab(self) -> np.ndarray | None:
        ok, frame = self._cap.read()
        if (not ok or frame is None) and self.config.loop_file and self.config.is_file:
            self._cap.set(_cv2().CAP_PROP_POS_FRAMES, 0)
            ok, frame = self._cap.read()
        return frame if ok and frame is not None else None

    def _reader(self) -> None:
        while not self._stop.is_set():
            frame = self._grab()
            if frame is None:
                time.sleep(0.005)
                continue
            with self._cond:
                self._frame = frame
                self._frame_id += 1
                self._cond.notify_all()

    def read_raw(self) -> np.ndarray:
        """The next source frame (BGR, source size)."""
        if self._cap is None:
            raise HardwareError(f"{self._what()}: read() before connect()")
        if self._thread is None:
            deadline = time.monotonic() + self.config.timeout_s
            while True:
                frame = self._grab()
                if frame is not None:
                    return frame
                if self.config.is_file or time.monotonic() > deadline:
                    break
                time.sleep(0.005)
        else:
            with self._cond:
                got = self._cond.wait_for(lambda: self._frame_id > self._read_id, timeout=self.config.timeout_s)
                if got:
                    self._read_id = self._frame_id
                    return self._frame
        raise HardwareError(
            f"{self._what()} gave no frame within {self.config.timeout_s:g} s"
            + (" (end of file)" if self.config.is_file else "") + f": {self._hint()}"
        )

    def read(self) -> np.ndarray:
        """The next frame, cropped, resized and in RGB: uint8 [height, width, 3]."""
        frame = self.read_raw()
        self.frames_read += 1
        return self.process(frame)

    def process(self, frame: np.ndarray) -> np.ndarray:
        cv2 = _cv2()
        h, w = frame.shape[:2]
        if self.config.crop is not None:
            top, left, ch, cw = self.config.crop
            if top + ch > h or left + cw > w:
                raise HardwareError(
                    f"{self._what()}: camera.crop {list(self.config.crop)} does not fit its {w}x{h} frames"
                )
        else:
            aspect = self.config.width / self.config.height
            cw, ch = (w, int(round(w / aspect))) if w / h < aspect else (int(round(h * aspect)), h)
            top, left = (h - ch) // 2, (w - cw) // 2
        window = frame[top : top + ch, left : left + cw]
        resized = cv2.resize(window, (self.config.width, self.config.height), interpolation=cv2.INTER_AREA)
        if resized.ndim == 2:
            resized = cv2.cvtColor(resized, cv2.COLOR_GRAY2RGB)
        else:
            resized = cv2.cvtColor(resized, cv2.COLOR_BGR2RGB)
        return np.ascontiguousarray(resized, dtype=np.uint8)
