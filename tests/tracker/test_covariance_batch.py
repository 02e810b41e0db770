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
