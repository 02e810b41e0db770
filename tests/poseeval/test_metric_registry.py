"""The metric registry: the BOP19 metrics with their thresholds, and a new metric is one registry entry that
scoring, the tables and the JSON pick up (on the tiny rendered dataset)."""

import numpy as np
import pytest
from evaldata import gt_estimates, make_dataset

from posebop.results import Estimate
from poseeval import errors as E
from poseeval import metrics as M
from poseeval.report import summary_table
from poseeval.scoring import METRICS, EvalSettings, evaluate, metric_thresholds


class CentreDistance(M.Metric):
    """Distance between the estimated and GT centres / diameter: a metric a user could add."""

    name, label = "centre", "centre"

    def thresholds(self):
        return np.array([0.05, 0.1]), None

    def errors(self, img, obj_id, model, T_gts_mm, valid_ids, T_co):
        t = M.mm(T_co)[:3, 3]
        return np.array([np.linalg.norm(t - Tg[:3, 3]) / model.diameter_mm for Tg in T_gts_mm])


def test_the_registry_holds_the_bop19_metrics_with_their_thresholds():
    assert METRICS == ("vsd", "mssd", "mspd") and tuple(M.METRICS) == METRICS
    th, tau = metric_thresholds("vsd")
    assert len(th) == 100 and tau is not None and set(tau.tolist()) == set(range(len(E.VSD_TAUS)))
    assert np.array_equal(metric_thresholds("mspd")[0], np.arange(5, 51, 5))
    assert M.METRICS["vsd"].needs_depth and not M.METRICS["mssd"].needs_depth
    with pytest.raises(ValueError, match="vsd, mssd, mspd"):
        EvalSettings(metrics=("add",))


def test_a_new_metric_is_one_registry_entry(tmp_path, monkeypatch):
    root = tmp_path / "ds"
    data = make_dataset(root, n_scenes=1, n_images=2)
    monkeypatch.setitem(M.METRICS, "centre", CentreDistance())
    ests = gt_estimates(data["gt"])
    off = ests[0].T_co.copy()
    off[0, 3] += 0.5  # far off: wrong at both thresholds
    ests[0] = Estimate(ests[0].scene_id, ests[0].im_id, ests[0].obj_id, ests[0].score, off, ests[0].time)
    (res,) = evaluate(root, [("m", ests)], EvalSettings(metrics=("centre", "mssd")))
    s = res.summary()
    n = len(ests)
    assert s["AR_centre"] == pytest.approx((n - 1) / n) and s["precision_centre"] == pytest.approx((n - 1) / n)
    assert s["AR_centre"] == pytest.approx(s["AR_mssd"])  # the same one estimate wrong for both
    assert "AR centre" in summary_table([res]) and "precision centre" in summary_table([res])


def test_a_registered_metric_joins_the_headline_ar_only_when_asked_for(tmp_path, monkeypatch):
    root = tmp_path / "ds"
    data = make_dataset(root, n_scenes=1, n_images=1)
    monkeypatch.setitem(M.METRICS, "centre", CentreDistance())
    assert M.headline_metrics() == ("vsd", "mssd", "mspd")
    ests = gt_estimates(data["gt"])
    (default,) = evaluate(root, [("m", ests)], EvalSettings(metrics=M.headline_metrics()))
    (asked,) = evaluate(root, [("m", ests)], EvalSettings(metrics=(*M.headline_metrics(), "centre")))
    assert "AR_centre" not in default.summary() and "AR_centre" in asked.summary()
