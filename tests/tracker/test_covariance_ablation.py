"""The covariance model's ablation switches (the paper's covariance table) change what they say, only that."""

import dataclasses

import numpy as np

from tracker.config import CovarianceConfig
from tracker.covariance import measurement_cov

T_co = np.eye(4)
T_co[:3, 3] = [0.2, -0.1, 0.6]  # off the optical axis


def _trans(cfg, n_px=5000.0):
    return measurement_cov(T_co, n_px, cfg)[3:, 3:]


def test_decoupled_c_prime_model_is_elongated_along_the_ray():
    cov = _trans(CovarianceConfig())
    ray = T_co[:3, 3] / np.linalg.norm(T_co[:3, 3])
    w, v = np.linalg.eigh(cov)
    assert abs(abs(v[:, -1] @ ray) - 1.0) < 1e-9 and w[-1] > 10 * w[0]


def test_camera_frame_variant_is_elongated_along_the_optical_axis():
    cov = _trans(CovarianceConfig(frame="camera"))
    w, v = np.linalg.eigh(cov)
    assert abs(abs(v[2, -1]) - 1.0) < 1e-9


def test_isotropic_variant_keeps_the_total_variance():
    base, iso = _trans(CovarianceConfig()), _trans(CovarianceConfig(translation="isotropic"))
    assert np.allclose(iso, iso[0, 0] * np.eye(3)) and np.isclose(np.trace(iso), np.trace(base))


def test_constant_variant_ignores_the_pixel_count():
    cfg = CovarianceConfig(pixel_dependent=False, constant_n_px=8000.0)
    assert np.allclose(measurement_cov(T_co, 100.0, cfg), measurement_cov(T_co, 90000.0, cfg))
    assert np.allclose(measurement_cov(T_co, 1.0, cfg),
                       measurement_cov(T_co, 8000.0, dataclasses.replace(cfg, pixel_dependent=True)))
    assert not np.allclose(measurement_cov(T_co, 100.0, CovarianceConfig()),
                           measurement_cov(T_co, 90000.0, CovarianceConfig()))
