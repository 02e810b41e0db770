"""``tracker fit-covariance``: the robust fit of sigma(n_px) = a exp(-b n_px) and the command end to end."""

import numpy as np
import pytest
import yaml

from tests.tracker.test_offline import make_dataset
from tracker.cli import main
from tracker.covariance import load_covariance_yaml
from tracker.fit_covariance import fit_sigma

CASES = [(2.6e-3, 2.0e-5, 2), (2.2e-2, 1.5e-5, 1), (0.14, 3.7e-5, 3)]  # the paper's xy, z, rotation


def _samples(a, b, k, n=6000, gross=0.0, seed=0):
    rng = np.random.default_rng(seed)
    n_px = rng.uniform(500, 80000, n)
    r = rng.standard_normal((n, k)) * (a * np.exp(-b * n_px))[:, None]
    bad = rng.random(n) < gross
    r[bad] = rng.uniform(-30 * a, 30 * a, (int(bad.sum()), k))  # flips, depth-scale errors...
    return n_px, r


@pytest.mark.parametrize("a,b,k", CASES)
def test_fit_recovers_a_b_without_gross_errors(a, b, k):
    f = fit_sigma(*_samples(a, b, k))
    assert f.a == pytest.approx(a, rel=0.1) and f.b == pytest.approx(b, rel=0.1)


@pytest.mark.parametrize("a,b,k", CASES)
def test_fit_is_robust_to_ten_percent_gross_errors(a, b, k):
    f = fit_sigma(*_samples(a, b, k, gross=0.1, seed=1))
    assert f.a == pytest.approx(a, rel=0.2) and f.b == pytest.approx(b, rel=0.2)


def test_fit_needs_data():
    with pytest.raises(ValueError, match="at least 10"):
        fit_sigma(np.ones(3), np.ones(3))


def test_cli_fit_covariance_writes_yaml_and_plot(tmp_path, capsys):
    lay, det_csv, _ = make_dataset(tmp_path / "ds", n_frames=60)
    out, png = tmp_path / "cov.yaml", tmp_path / "fit.png"
    assert main(["fit-covariance", str(lay.root), str(det_csv), "--out", str(out), "--plot", str(png)]) == 0
    cfg = load_covariance_yaml(out)  # the tracker's loader
    assert cfg.xy_a > 0 and cfg.z_a > 0 and cfg.rot_a > 0
    assert png.stat().st_size > 1000
    assert "matched" in capsys.readouterr().out
    out2 = tmp_path / "cfg.yaml"
    assert main(["fit-covariance", str(lay.root), str(det_csv), "--out", str(out2), "--format", "config"]) == 0
    assert set(yaml.safe_load(out2.read_text())) == {"covariance"}
