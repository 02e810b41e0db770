"""H.264 MP4s: decoded back with PyAV they hold the frames written, at the size and rate written, in a codec
and pixel format browsers play, with the index before the data; a failed write leaves no file."""

from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pytest

from poseview.video import Mp4Writer, write_mp4


def _frames(n: int, height: int, width: int) -> list[np.ndarray]:
    """A bright square moving right over a dark gradient (something the encoder cannot flatten away)."""
    out = []
    for i in range(n):
        img = np.zeros((height, width, 3), np.uint8)
        img[..., 2] = np.linspace(0, 120, width, dtype=np.uint8)[None, :]
        x = 4 + 6 * i
        img[20:50, x:x + 30] = (230, 40, 40)
        out.append(img)
    return out


def _decode(path: Path) -> tuple[dict, list[np.ndarray]]:
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        ctx = stream.codec_context
        info = dict(codec=ctx.name, pix_fmt=ctx.pix_fmt, size=(ctx.height, ctx.width), rate=stream.average_rate,
                    seconds=float(stream.duration * stream.time_base))
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
    return info, frames


@pytest.mark.parametrize("height,width", [(120, 160), (121, 163)])
def test_h264_mp4_decodes_to_the_frames_written(tmp_path, height, width):
    frames = _frames(12, height, width)
    path = tmp_path / "clip.mp4"
    assert write_mp4(path, iter(frames), fps=15.0) == 12
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]  # no temporary file left
    info, decoded = _decode(path)
    assert info["codec"] == "h264" and info["pix_fmt"] == "yuv420p"
    even_h, even_w = height + height % 2, width + width % 2
    assert info["size"] == (even_h, even_w)
    assert info["rate"] == Fraction(15) and info["seconds"] == pytest.approx(12 / 15)
    assert len(decoded) == 12 and all(f.shape == (even_h, even_w, 3) for f in decoded)
    # lossy, but the picture is the one written: the square sits where it was drawn in every frame
    for i, (src, dec) in enumerate(zip(frames, decoded, strict=True)):
        assert np.abs(dec[:height, :width].astype(int) - src).mean() < 4.0, i
    data = path.read_bytes()
    assert data.index(b"moov") < data.index(b"mdat")  # faststart: the index first, playable while loading


def test_a_failed_write_leaves_no_file(tmp_path):
    path = tmp_path / "clip.mp4"
    frames = _frames(3, 120, 160)
    with pytest.raises(ValueError, match="the first was 160x120"):
        with Mp4Writer(path, 30.0) as writer:
            writer.write(frames[0])
            writer.write(frames[1][:, :100])
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="no frames"):
        write_mp4(path, [], 30.0)
    assert list(tmp_path.iterdir()) == []
