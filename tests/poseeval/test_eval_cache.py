"""The scoring cache (models, depth renderer, GT renders kept across scenes and calls) changes no score: tallies
equal to the last digit those of an evaluator that keeps no render, on a tiny rendered dataset."""

from pathlib import Path

import numpy as np
from evaldata import gt_estimates, make_dataset

from posebop.results import Estimate
from poseeval.dataset import EvalDataset
from poseeval.scoring import EstimateSet, EvalSettings, ScoringCache, evaluate, evaluate_scene, process_cache


def _noisy(ests: list[Estimate], seed: int) -> list[Estimate]:
    rng = np.random.default_rng(seed)
    out = []
    for e in ests:
        T = e.T_co.copy()
        T[:3, 3] += rng.normal(0.0, 0.004, 3)
        out.append(Estimate(e.scene_id, e.im_id, e.obj_id, float(rng.uniform(0.1, 1.0)), T, e.time))
    return out


def _tallies(root: Path, files: list[list[Estimate]], cache: ScoringCache) -> list:
    settings = EvalSettings()
    ds = EvalDataset(root, settings.split)
    scene_ids = ds.layout.scene_ids()
    targets = ds.targets("all", scene_ids, settings.visib_min)
    out = []
    for sid in scene_ids:
        sets = [EstimateSet.from_estimates([e for e in f if e.scene_id == sid]) for f in files]
        for st in evaluate_scene(str(root), sid, targets[sid], sets, settings, cache=cache):
            out.append((st.counts, {o: (t.targets, t.submitted, {m: v.tolist() for m, v in t.tp.items()})
                                    for o, t in sorted(st.tallies.items())}))
    return out


def test_kept_gt_renders_give_the_scores_of_an_evaluator_keeping_none(tmp_path):
    root = tmp_path / "ds"
    data = make_dataset(root, n_scenes=2, n_images=3)
    gt = gt_estimates(data["gt"])
    files = [_noisy(gt, 0), _noisy(gt, 1), gt]
    with ScoringCache(max_render_bytes=0) as none_kept:  # every GT render made anew for every estimate
        reference = _tallies(root, files, none_kept)
        assert none_kept.hits == 0
    with ScoringCache() as kept:
        first = _tallies(root, files, kept)
        misses = kept.misses
        again = _tallies(root, files, kept)  # a later call: every GT render is reused
        assert kept.hits > 0 and kept.misses == misses
    assert first == reference
    assert again == reference
    # the public entry point (this process's cache, workers 1 in process) gives the same scores twice
    s1 = [r.summary() for r in evaluate(root, [("a", files[0]), ("b", files[1])], EvalSettings())]
    assert process_cache().misses > 0
    s2 = [r.summary() for r in evaluate(root, [("a", files[0]), ("b", files[1])], EvalSettings())]
    assert s1 == s2



def _ordered_tallies(states) -> list:
    """Counts and tallies in the order they were made (the order files' results are reported in)."""
    return [(st.counts, [(o, t.targets, t.submitted, {m: v.tolist() for m, v in t.tp.items()})
                         for o, t in st.tallies.items()]) for st in states]


def test_files_scored_together_get_the_tallies_each_gets_alone(tmp_path):
    """Files that share estimates (a threshold sweep: subsets of one run, reorderings, duplicates, ties, an
    object absent from an image, an empty file) are scored once per distinct (image, object) rows; each file's
    counts and tallies, in the order they are made, are those it gets scored alone."""
    root = tmp_path / "ds"
    data = make_dataset(root, n_scenes=1, n_images=4, scene_objs={1: (1, 2, 3, 3)})
    rng = np.random.default_rng(7)
    base = _noisy(gt_estimates(data["gt"]), 0) + _noisy(gt_estimates(data["gt"]), 1)  # duplicates of each
    absent = Estimate(1, 0, 4, 0.5, base[0].T_co.copy(), 0.1)  # an object no image holds
    tied = [Estimate(e.scene_id, e.im_id, e.obj_id, 0.5, e.T_co, e.time) for e in base]  # every score tied
    files = [base, base[::-1], tied, tied[::-1], [], base + [absent]]
    files += [[e for e in base if rng.random() < p] for p in (0.3, 0.5, 0.7, 0.7)]  # nested and equal subsets
    files.append(list(files[-1]))
    settings = EvalSettings()
    ds = EvalDataset(root, settings.split)
    targets = ds.targets("all", [1], settings.visib_min)[1]
    sets = [EstimateSet.from_estimates(f) for f in files]
    with ScoringCache() as cache:
        together = _ordered_tallies(evaluate_scene(str(root), 1, targets, sets, settings, cache=cache))
        alone = [_ordered_tallies(evaluate_scene(str(root), 1, targets, [s], settings, cache=cache))[0]
                 for s in sets]
    assert together == alone
    assert together[0] != together[2]  # ties change which duplicate is evaluated: the files do differ
    assert sum(t[0]["submitted"] for t in together) > 0
