"""Image files of a BOP dataset: 8-bit RGB PNG, 16-bit depth PNG (depth_mm = value x depth_scale), masks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from posebop.errors import BopFormatError
from posecore.lazy import lazy_module

cv2 = lazy_module("cv2")  # imported on first use (its import sets LD_LIBRARY_PATH)

# Fixed PNG settings (the same pixels always give the same bytes), chosen for encoding speed: measured at
# 640x480, zlib level 1 with the "up" filter encodes RGB 2.4x faster than level 3 for 9 % larger files, and
# binary masks without filtering, run-length coded, 3.5x faster and smaller.
def _png_params(kind: str) -> list[int]:
    if kind == "image":
        return [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]
    return [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE,
            cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE]


def write_png(path: Path, image: np.ndarray, kind: str = "image") -> None:
    """Write an RGB (H, W, 3) uint8, a grey uint8 or a uint16 image; RGB order in, as BOP stores it.
    ``kind="mask"`` picks settings for 0/255 masks."""
    img = image
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), img, _png_params(kind)):
        raise OSError(f"{path}: could not write PNG")


def encode_png(image: np.ndarray, kind: str = "image") -> bytes:
    """The bytes :func:`write_png` writes for ``image`` (the same encoder and settings), to write or reuse."""
    img = image
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", img, _png_params(kind))
    if not ok:
        raise OSError("could not encode PNG")
    return buf.tobytes()


def _read(path: Path, flags: int) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise BopFormatError(f"{path}: image is missing")
    img = cv2.imread(str(path), flags)
    if img is None:
        raise BopFormatError(f"{path}: not a readable image")
    return img


def read_rgb(path: Path) -> np.ndarray:
    return cv2.cvtColor(_read(path, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def read_mask(path: Path) -> np.ndarray:
    """A boolean mask (non-zero pixels)."""
    return _read(path, cv2.IMREAD_UNCHANGED) > 0


def depth_to_png(depth_m: np.ndarray, depth_scale: float) -> np.ndarray:
    """uint16 depth image from metres; 0 where there is no surface (depth <= 0 or not finite)."""
    d = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    # every pixel through the same operations, the others zeroed before the cast (no masked gather and scatter)
    with np.errstate(invalid="ignore", over="ignore"):
        x = d * 1000.0
        x /= depth_scale
        np.round(x, out=x)
        np.clip(x, 0, 65535, out=x)
    x[~valid] = 0.0
    return x.astype(np.uint16)


def read_depth(path: Path, depth_scale: float) -> np.ndarray:
    """Depth in metres (float64); 0 where there is no measurement."""
    raw = _read(path, cv2.IMREAD_UNCHANGED)
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise BopFormatError(f"{path}: depth must be a single-channel uint16 PNG, got {raw.dtype} {raw.shape}")
    return raw.astype(np.float64) * depth_scale / 1000.0
