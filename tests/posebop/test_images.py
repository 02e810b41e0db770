"""Depth PNG values and PNG bytes: the fast paths give exactly what the plain formulations give."""

import numpy as np

from posebop.images import depth_to_png, encode_png, write_png


def _masked_reference(depth_m, depth_scale):
    d = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    out = np.zeros(d.shape, dtype=np.uint16)
    out[valid] = np.clip(np.round(d[valid] * 1000.0 / depth_scale), 0, 65535).astype(np.uint16)
    return out


def test_depth_to_png_equals_the_masked_formula_on_every_kind_of_pixel():
    rng = np.random.default_rng(0)
    d = rng.uniform(-1.0, 80.0, (48, 64))
    for value, share in ((np.nan, 0.05), (np.inf, 0.02), (-np.inf, 0.02), (0.0, 0.1), (1e300, 0.01)):
        d[rng.random(d.shape) < share] = value
    ties = np.round(rng.uniform(0.0, 3.0, (48, 64)) * 2000.0) / 2000.0  # exact half-millimetres
    for depth in (d, ties):
        for scale in (1.0, 0.1, 0.25):
            got = depth_to_png(depth, scale)
            assert got.dtype == np.uint16
            assert np.array_equal(got, _masked_reference(depth, scale))


def test_encoded_png_is_the_written_file(tmp_path):
    rng = np.random.default_rng(1)
    mask = np.zeros((48, 64), np.uint8)
    mask[10:30, 5:40] = 255
    rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    depth = rng.integers(0, 5000, (48, 64)).astype(np.uint16)
    for name, img, kind in (("m", mask, "mask"), ("rgb", rgb, "image"), ("d", depth, "image")):
        write_png(tmp_path / f"{name}.png", img, kind)
        assert (tmp_path / f"{name}.png").read_bytes() == encode_png(img, kind)
