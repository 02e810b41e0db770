"""MP4 videos that browsers play: H.264 (libx264), yuv420p, the index at the front (faststart), written with
PyAV's bundled FFmpeg (no system ffmpeg), atomically (a temporary file in the same folder, then a rename)."""

from __future__ import annotations

import os
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path
from types import TracebackType

import av
import numpy as np

CODEC = "libx264"


def even_size(frame: np.ndarray) -> np.ndarray:
    """``frame`` (H x W x 3) padded by one replicated row/column where H or W is odd: yuv420p needs even sizes."""
    pad_h, pad_w = frame.shape[0] % 2, frame.shape[1] % 2
    if not (pad_h or pad_w):
        return frame
    return np.pad(frame, ((0, pad_h), (0, pad_w), (0, 0)), mode="edge")


class Mp4Writer:
    """Frame-by-frame H.264 MP4 writer; the file appears at ``path`` only when :meth:`close` succeeds (use it as
    a context manager: an exception inside the block removes the temporary file). Every frame must have the
    first frame's size (RGB, uint8, H x W x 3; odd sizes are padded to even)."""

    def __init__(self, path: Path, fps: float, crf: int = 20) -> None:
        if fps <= 0:
            raise ValueError(f"{path}: frame rate must be positive, got {fps}")
        self.path = Path(path)
        self.fps = float(fps)
        self.crf = int(crf)
        self.frames = 0
        self._tmp = self.path.with_name(self.path.name + ".tmp")
        self._container: av.container.OutputContainer | None = None
        self._stream: av.video.stream.VideoStream | None = None
        self._shape: tuple[int, ...] | None = None

    def _open(self, shape: tuple[int, ...]) -> None:
        # faststart moves the index before the data, so a browser starts playing before the whole file arrives
        self._container = av.open(str(self._tmp), mode="w", format="mp4", options={"movflags": "+faststart"})
        # the rate as a fraction: 30 -> 30/1, 29.97 -> 2997/100 (time stamps stay exact)
        stream = self._container.add_stream(CODEC, rate=Fraction(self.fps).limit_denominator(1001))
        stream.width, stream.height = shape[1] + shape[1] % 2, shape[0] + shape[0] % 2
        stream.pix_fmt = "yuv420p"
        # veryfast: half the encode time of the default preset (medium) at the same size for these clips
        stream.options = {"crf": str(self.crf), "preset": "veryfast"}
        self._stream = stream
        self._shape = shape

    def write(self, rgb: np.ndarray) -> None:
        """Append one RGB frame."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"{self.path}: frame {self.frames} must be H x W x 3 uint8 RGB, "
                             f"got {rgb.shape} {rgb.dtype}")
        if self._container is None:
            self._open(rgb.shape)
        elif rgb.shape != self._shape:
            raise ValueError(f"{self.path}: frame {self.frames} is {rgb.shape[1]}x{rgb.shape[0]}, "
                             f"the first was {self._shape[1]}x{self._shape[0]}")
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(even_size(rgb)), format="rgb24")
        self._container.mux(self._stream.encode(frame))
        self.frames += 1

    def close(self) -> Path:
        """Flush the encoder and move the finished file into place; ``path``."""
        if self._container is None:
            raise ValueError(f"{self.path}: no frames to write")
        self._container.mux(self._stream.encode(None))
        self._container.close()
        self._container = None
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file (nothing appears at ``path``)."""
        if self._container is not None:
            self._container.close()
            self._container = None
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> Mp4Writer:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_mp4(path: Path, frames: Iterable[np.ndarray], fps: float, crf: int = 20) -> int:
    """Write RGB frames (H x W x 3 uint8) as a browser-playable H.264 MP4 at ``fps``; the number of frames."""
    with Mp4Writer(path, fps, crf) as writer:
        for rgb in frames:
            writer.write(rgb)
    return writer.frames
