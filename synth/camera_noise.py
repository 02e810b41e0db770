"""An imperfect camera (``scene.sensor``; off by default): what a real RGB-D camera adds to a perfect render.

RGB: a per-frame exposure gain (log-normal) and white balance (per-channel gains), then signal-dependent sensor
noise (shot noise with variance proportional to the signal, plus read noise), rounded back to 8 bits.

Depth, modelled on an active-stereo camera such as the RealSense D435 (depth from disparity ``d = f b / z``):
noise on the disparity (so the depth's sigma grows with the square of the distance), disparity quantised to
sub-pixel steps, holes where the stereo match fails: near depth edges (the two views see different surfaces)
and on dark surfaces (too little texture or IR return).

Every frame draws from its own stream, ``SeedSequence(dataset seed, spawn_key=(scene, SENSOR_STREAM, frame))``,
so a frame's noise depends on the dataset seed, scene and frame only, and the other random streams of a scene
are untouched by switching the sensor on.
"""

from __future__ import annotations

import numpy as np

SENSOR_STREAM = 0x5E45  # a spawn key apart from the scene's own streams (synth.plan.STREAMS)


def frame_rng(dataset_seed: int, scene_id: int, frame: int) -> np.random.Generator:
    """The sensor noise stream of one frame."""
    return np.random.default_rng(np.random.SeedSequence(int(dataset_seed),
                                                        spawn_key=(int(scene_id), SENSOR_STREAM, int(frame))))


def noisy_rgb(rgb: np.ndarray, cfg, rng: np.random.Generator) -> np.ndarray:
    """``rgb`` (H, W, 3) uint8 through the sensor model of ``cfg`` (a ``SensorConfig``)."""
    x = rgb.astype(np.float64)
    gain = float(np.exp(rng.normal(0.0, cfg.exposure_jitter)))
    wb = np.exp(rng.normal(0.0, cfg.white_balance_jitter, size=3))
    x = x * gain * wb
    # shot noise: variance proportional to the signal (in 8-bit units), plus signal-independent read noise
    sigma = np.sqrt(cfg.shot_noise * np.maximum(x, 0.0) + cfg.read_noise ** 2)
    x = x + sigma * rng.standard_normal(x.shape)
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def noisy_depth(depth: np.ndarray, rgb: np.ndarray, cfg, rng: np.random.Generator) -> np.ndarray:
    """``depth`` (H, W) m (0 = none) through the active-stereo model of ``cfg``; ``rgb`` (the clean render) says
    which surfaces are dark. Holes are 0."""
    import cv2

    z = np.asarray(depth, np.float64)
    valid = np.isfinite(z) & (z > 0)
    fb = cfg.focal_px * cfg.baseline_m  # disparity (px) x depth (m)
    d = np.where(valid, fb / np.where(valid, z, 1.0), 0.0)
    d = d + cfg.disparity_sigma_px * rng.standard_normal(z.shape)
    if cfg.disparity_step_px > 0:
        d = np.rint(d / cfg.disparity_step_px) * cfg.disparity_step_px
    out = np.where(valid & (d > 0), fb / np.maximum(d, 1e-9), 0.0)
    # depth edges: a jump larger than edge_rel of the distance between neighbours, widened by edge_px
    zz = np.where(valid, z, 0.0)
    jump = np.zeros(z.shape, bool)
    jx = np.abs(np.diff(zz, axis=1)) > cfg.edge_rel * np.maximum(zz[:, 1:], zz[:, :-1])
    jy = np.abs(np.diff(zz, axis=0)) > cfg.edge_rel * np.maximum(zz[1:], zz[:-1])
    jump[:, 1:] |= jx
    jump[:, :-1] |= jx
    jump[1:] |= jy
    jump[:-1] |= jy
    if cfg.edge_px > 0:
        k = 2 * int(cfg.edge_px) + 1
        jump = cv2.dilate(jump.astype(np.uint8), np.ones((k, k), np.uint8)) > 0
    u = rng.random(z.shape)
    holes = jump & (u < cfg.edge_hole_prob)
    grey = np.asarray(rgb, np.float64).mean(axis=2)
    holes |= (grey < cfg.dark_level) & (rng.random(z.shape) < cfg.dark_hole_prob)
    out[holes] = 0.0
    return out


def recorded_frame(cfg, scene_id: int, k: int, rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Frame ``k`` of a scene as the imperfect camera of ``cfg.scene.sensor`` (``cfg``: a ``DatasetConfig``)
    records it: the noisy RGB (uint8) and the noisy depth as a PNG array (uint16, ``scene.render.depth_scale``)."""
    from posebop.images import depth_to_png

    rng = frame_rng(cfg.seed, scene_id, k)
    sensor = cfg.scene.sensor
    noisy_d = noisy_depth(np.where(np.isfinite(depth), depth, 0.0), rgb, sensor, rng)
    return noisy_rgb(rgb, sensor, rng), depth_to_png(noisy_d, cfg.scene.render.depth_scale)
