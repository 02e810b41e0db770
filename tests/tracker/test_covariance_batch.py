"""The stacked covariance model (one call per frame) equals the per-measurement functions to the last digit."""

import numpy as np
import pytest

from posecore.geometry import se3_exp
from tracker.config import CovarianceConfig
from tracker.covariance import (
    camera_cov,
    measurement_cov,
    measurement_covs,
    world_measurement_cov,
    world_measurement_covs,
)


@pytest.mark.parametrize("cfg", [CovarianceConfig(), CovarianceConfig(frame="camera", translation="isotropic"),
                                 CovarianceConfig(pixel_dependent=False)])
def test_stacked_covariances_equal_the_per_measurement_ones(cfg):
    rng = np.random.default_rng(3)
    cam = camera_cov(0.002, 0.003)
    for n in (1, 2, 7, 12):
        T = np.stack([se3_exp(np.r_[rng.normal(size=3), rng.normal(0, 0.5, 2), rng.uniform(0.2, 3.0)])
                      for _ in range(n)])
        n_px = rng.uniform(0.0, 80000.0, n)
        one = np.stack([measurement_cov(T[i], n_px[i], cfg) for i in range(n)])
        assert np.array_equal(measurement_covs(T, n_px, cfg), one)
        world = np.stack([world_measurement_cov(T[i], one[i], cam) for i in range(n)])
        assert np.array_equal(world_measurement_covs(T, one, cam), world)


def test_stacked_ray_directions_equal_the_per_centre_ones():
    from tracker.covariance import ray_direction, ray_directions

    rng = np.random.default_rng(4)
    t = np.concatenate([rng.normal(size=(2000, 3)) * 10.0 ** rng.uniform(-3, 2, (2000, 1)),
                        [[0.0, 0.0, 0.0], [1e-12, 0.0, 0.0], [np.nan, 0.0, 1.0], [np.inf, 0.0, 0.0]]])
    one = np.stack([ray_direction(x) for x in t])
    assert np.array_equal(ray_directions(t), one)


def test_stacked_pose_checks_equal_clean_pose():
    from tracker.tracker import clean_pose, clean_poses

    rng = np.random.default_rng(5)
    good = [se3_exp(rng.normal(size=6)) for _ in range(300)]
    noisy = [T + np.pad(rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-9, -2), ((0, 1), (0, 1))) for T in good]
    bad = [np.full((4, 4), np.nan), np.diag([1.0, 1.0, -1.0, 1.0]), np.eye(4) * 2.0,
           np.vstack([np.eye(4)[:3], [0.0, 0.0, 0.1, 1.0]]), np.eye(4) + np.inf]
    Ts = good + noisy + bad
    order = rng.permutation(len(Ts))
    Ts = [Ts[i] for i in order]
    for batch in (Ts, Ts[:1], [], Ts[:5] + [np.eye(3)], Ts[:3] + ["not a pose"]):  # the last two: one at a time
        expected = [clean_pose(T) for T in batch]
        got = clean_poses(batch)
        assert len(got) == len(expected)
        for g, e in zip(got, expected, strict=True):
            assert (g is None and e is None) or np.array_equal(g, e)
    assert sum(p is None for p in clean_poses(Ts)) >= len(bad)
