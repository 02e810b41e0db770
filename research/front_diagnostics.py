"""Three diagnostics behind the authors-oracle findings (results/authors_oracle_findings.md).

``births RUN.h5``: why tracks start beside an established one. At each track's first frame, the nearest live
same-label track with at least 5 measurements, and whether the new track's first state lay within its gates
(translation ``--gate-t`` m, rotation ``--gate-deg``) and whether that track was measured in the frame.

``credit DATASET SCENES CSV...``: the accuracy of the matched outputs of results files. Per metric (MSSD,
MSPD), from the evaluator's counts per threshold: the share of outputs matched at its loosest threshold, the
mean credit of those (the fraction of thresholds they pass), and the split of the false share (1 - that
metric's precision) into wrong outputs (matched at no threshold) and partial credit on matched ones.

``duplicates DATASET SCENES CSV``: the outputs of a results file by what they are. Each output against the
instances of its object in its image (visib_fract >= 0.05, translation only): within ``--near`` m of one, farther
but with another output of that object in the image within ``--near`` of one (a duplicate), wrong and alone, or
with no visible instance of its object there; for the duplicates of a tracker's run (``--run RUN.h5``, its track
states at the same frames) their measurement counts, their distance to the nearest instance and the share of that
offset along the camera ray.

    .venv/bin/python -m research.front_diagnostics births RUN.h5
    .venv/bin/python -m research.front_diagnostics credit DATASET 3,4,5,6,7,8,9 A.csv B.csv
    .venv/bin/python -m research.front_diagnostics duplicates DATASET 3,4,5,6,7,8,9 RUN.csv --run RUN.h5
    .venv/bin/python -m research.front_diagnostics ceiling DATASET 3,4,5,6,7,8,9 RUN.h5 --recalls 0.445 0.545
    .venv/bin/python -m research.front_diagnostics rivals DATASET 3,4,5,6,7,8,9 RUN.h5 ESTIMATES.csv
    .venv/bin/python -m research.front_diagnostics lookahead DATASET 0,1,2 ESTIMATES.csv --preset P --lags 0 5 29

``ranking DATASET SCENES RUN.h5 --recall R [--estimates ESTIMATES.csv]``: the same bound with the outputs taken
in the order of scores made of what a track holds (its covariance volumes, measurement counts, recency,
distance, speed) instead of by their credit: how much of the ceiling a rule on one such score could reach; with
the run's input estimates also scores from the measurements each track took (their pixels, the credit the
covariance model predicts from them, the state's residuals to them).

``rivals DATASET SCENES RUN.h5 ESTIMATES.csv``: the outputs of a run that are wrong (no MSSD credit at any
threshold while a valid instance of their object is in the image) and why the tracker chose them: whether the run
held a state of that object in that image with MSSD credit that it did not output, and what that state lacked
(confidence, or it lost the same-label rule to the wrong one's measurement count or score); per (scene, object)
the wrong outputs and the share of the per-frame estimates (ESTIMATES.csv, the run's input) with no MSSD credit;
and the MSSD precision a perfect choice among the run's own states of those images would add (``--figure PNG``:
per (scene, object) the tracker's wrong share against the estimator's). With the CSV's
sidecar (its pixel counts) it also tries the one other signal the real estimator's behaviour offers (its wrong
outputs fall on objects that show few pixels): each state's mean pixel count over its measurements so far (each
measured frame's nearest same-object estimate), and counts where preferring the state with more pixels would
turn a wrong output into a credited one, and where it would turn a credited output into a wrong one.

``lookahead DATASET SCENES ESTIMATES.csv --preset P --lags 0 5 29``: how much more accurate the outputs get
when each measured state is taken as the smoother estimates it ``lag`` frames later (later measurements
included; the tracker's horizon bounds how far) instead of when it was new. The same outputs (the tracker's
causal rule decides which), only their poses differ; AR and precision per lag. Lag 0 is `tracker run`'s output.

``ceiling DATASET SCENES RUN.h5|ESTIMATES.csv``: the highest precision any choice of outputs can reach at a
recall, for every output a tracker run holds (each track's state at each frame, none suppressed: an output rule
only chooses among them) or every estimate of a results file. Each output's credit is bounded by the share of
the metrics' thresholds at which it is correct against some valid GT instance of its object
(:func:`poseeval.scoring.credit_bounds`), an (image, object) gives at most as much credit as it has instances,
and the outputs with the most credit are taken first: no output rule on those outputs lies above it.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np


def births(run: Path, gate_t: float = 0.1, gate_deg: float = 10.0, established: int = 5) -> tuple[Counter, list]:
    """(counts of each kind of track birth, rotation angles (deg) of the births outside the rotation gate only)."""
    from posebop.formats.tracks import iter_scenes
    from posecore.geometry import relative_rotation_angle

    kinds: Counter = Counter()
    angles: list[float] = []
    for scene in iter_scenes(Path(run)):
        trs = list(scene.tracks.values())
        at = {tr.track_id: {int(im): j for j, im in enumerate(tr.im_id)} for tr in trs}
        for tr in trs:
            im0, best = int(tr.im_id[0]), None
            for o in trs:
                j = at[o.track_id].get(im0)
                if o is tr or o.obj_id != tr.obj_id or j is None or o.t[0] >= tr.t[0]:
                    continue
                if int(np.sum(o.measured[:j])) < established:
                    continue
                d = float(np.linalg.norm(o.T_wo[j, :3, 3] - tr.T_wo[0, :3, 3]))
                a = float(np.degrees(relative_rotation_angle(o.T_wo[j, :3, :3], tr.T_wo[0, :3, :3])))
                if best is None or d < best[0]:
                    best = (d, a, bool(o.measured[j]))
            if best is None:
                kinds["no established same-label track alive"] += 1
                continue
            d, a, here = best
            where = ("within both gates" if d <= gate_t and a <= gate_deg else
                     "outside the rotation gate only" if d <= gate_t else "outside the translation gate")
            kinds[f"{where}, the established track {'measured' if here else 'not measured'} in that frame"] += 1
            if d <= gate_t and a > gate_deg:
                angles.append(a)
    return kinds, angles


def credit(dataset: Path, scenes: list[int], csvs: list[Path]) -> list[dict]:
    """Per results file: AR, precision and per metric (matched share, mean credit, wrong, partial)."""
    from poseeval.scoring import EvalSettings, evaluate

    st = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scenes), workers=1)
    out = []
    for path, res in zip(csvs, evaluate(Path(dataset), csvs, st), strict=True):
        s = res.summary()
        row = {"file": Path(path).name, "AR": s["AR"], "precision": s["precision"]}
        for m in ("mssd", "mspd"):
            prec = np.asarray(s["curves"][m]["precision"])
            matched = float(prec.max())
            row[m] = {"matched": matched, "credit": float(prec.mean()) / matched if matched else None,
                      "wrong": 1.0 - matched, "partial": matched - float(prec.mean())}
        out.append(row)
    return out


def precision_ceiling(bounds: list[tuple[tuple[int, int, int], int, float]], n_targets: int,
                      recalls: list[float]) -> dict:
    """From :func:`poseeval.scoring.credit_bounds`: the most recall any choice of the outputs reaches, and per
    recall in ``recalls`` the fewest outputs that can reach it and the precision bound there (None: out of
    reach). An (image, object)'s outputs add their bounds, most first, up to its number of instances."""
    groups: dict[tuple[int, int, int], tuple[int, list[float]]] = {}
    gains: list[float] = []
    for key, n, b in bounds:
        if n == 0:
            gains.append(0.0)
            continue
        groups.setdefault(key, (n, []))[1].append(b)
    for n, bs in groups.values():
        left = float(n)
        for b in sorted(bs, reverse=True):
            gains.append(min(b, max(0.0, left)))
            left -= b
    g = np.sort(np.asarray(gains, dtype=float))[::-1]
    cum = np.cumsum(g)
    total = float(cum[-1]) if len(cum) else 0.0
    points = {}
    for r in recalls:
        need = r * n_targets
        if n_targets == 0 or total < need:
            points[r] = None
            continue
        k = int(np.searchsorted(cum, need, side="left")) + 1
        points[r] = {"outputs": k, "precision": float(cum[k - 1]) / k}
    return {"outputs": len(gains), "targets": n_targets, "max_recall": total / n_targets if n_targets else 0.0,
            "points": points}


def precision_in_order(bounds: list[tuple[tuple[int, int, int], int, float]], n_targets: int,
                       order: np.ndarray, recall: float) -> float | None:
    """The precision bound when the outputs are taken in ``order`` (indices into ``bounds``) until their credit
    bounds reach ``recall`` (an (image, object) adding at most its number of instances); None: out of reach."""
    used: dict[tuple[int, int, int], float] = {}
    need, total = recall * n_targets, 0.0
    for k, i in enumerate(order, 1):
        key, n, b = bounds[i]
        if n:
            total += min(b, max(0.0, n - used.get(key, 0.0)))
            used[key] = used.get(key, 0.0) + b
        if n_targets and total >= need:
            return total / k
    return None


def _estimates_by_image(estimates: Path) -> tuple[dict[tuple[int, int, int], list[tuple[np.ndarray, float]]], bool,
                                                  list]:
    """(scene, image, object) -> [(T_co, visible pixels or NaN)] of a results CSV (pixels from its sidecar, when
    it has one), whether it had one, and its estimates."""
    from posebop.formats.sidecar import read_sidecar, sidecar_path
    from posebop.results import read_results

    rows = read_results(Path(estimates))[0]
    side = sidecar_path(estimates)
    n_px = read_sidecar(side, len(rows)).n_px if side.exists() else None
    out: dict[tuple[int, int, int], list[tuple[np.ndarray, float]]] = {}
    for r, e in enumerate(rows):
        out.setdefault((e.scene_id, e.im_id, e.obj_id), []).append(
            (np.asarray(e.T_co, dtype=float), np.nan if n_px is None else float(n_px[r])))
    return out, n_px is not None, rows


def _nearest(candidates: list[tuple[np.ndarray, float]], T_co: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The candidate (T_co, pixels) whose centre is nearest ``T_co``'s: the estimate a measured state took (the
    run does not store which; the nearest of its object's estimates in that image)."""
    if not candidates:
        return None
    return min(candidates, key=lambda c: float(np.linalg.norm(c[0][:3, 3] - T_co[:3, 3])))


def _state_scores(run: Path, dataset: Path, scenes: list[int], estimates: Path | None = None
                  ) -> tuple[list, dict[str, np.ndarray]]:
    """Every track state of ``run`` on ``scenes`` as an estimate (the frame's camera), and scores of them from
    what a track holds (low first = output first); with ``estimates`` (the run's input CSV) also scores from
    the measurements each state took (see :func:`_measurement_scores`)."""
    from posebop.formats.tracks import iter_scenes
    from posebop.layout import DatasetLayout
    from posebop.models import read_models_info
    from posebop.results import Estimate
    from posecore.geometry import invert
    from tracker.output import ellipsoid_volumes

    infos = read_models_info(DatasetLayout(Path(dataset)).models_dir / "models_info.json")
    diameter = {i: m.diameter for i, m in infos.items()}  # m
    frame_px = _estimates_by_image(estimates)[0] if estimates is not None else {}
    ests, rows, taken = [], [], []
    for sc in iter_scenes(Path(run), scenes):
        T_cw = {int(i): invert(T) for i, T in zip(sc.camera_im_id, sc.camera_T_wc, strict=True)}
        for tr in sc.tracks.values():
            measured = np.asarray(tr.measured, dtype=bool)
            n_meas = np.cumsum(measured)
            vt, vr = ellipsoid_volumes(np.asarray(tr.cov))
            last = None
            for j, im in enumerate(tr.im_id):
                last = j if measured[j] else last
                T_co = T_cw[int(im)] @ tr.T_wo[j]
                ests.append(Estimate(sc.scene_id, int(im), tr.obj_id, 1.0, T_co))
                if estimates is not None:
                    near = _nearest(frame_px.get((sc.scene_id, int(im), tr.obj_id), []), T_co) if measured[j] else None
                    taken.append((tr.track_id, sc.scene_id, T_co, near))
                speed = float(np.linalg.norm(tr.T_wo[j, :3, 3] - tr.T_wo[j - 1, :3, 3])) if j else np.inf
                rows.append((vt[j], vr[j], n_meas[j], np.inf if last is None else j - last,
                             measured[max(0, j - 9):j + 1].sum(), T_co[2, 3], speed, diameter[tr.obj_id]))
    f = np.array(rows, dtype=float).reshape(-1, 8)
    extra = _measurement_scores(taken, f[:, 1], f[:, 7], dataset) if estimates is not None else {}
    return ests, {
        "translation volume (vt)": f[:, 0],
        "rotation volume (vr)": f[:, 1],
        "vt x vr": f[:, 0] * f[:, 1],
        "(vt / diameter^3)^(1/3) + vr^(1/3)": np.cbrt(f[:, 0] / f[:, 7] ** 3) + np.cbrt(f[:, 1]),
        "measurements so far (most first)": -f[:, 2],
        "frames since the last measurement": f[:, 3],
        "measurements in the last 10 frames (most first)": -f[:, 4],
        "camera distance": f[:, 5],
        "speed per frame": f[:, 6],
    } | extra


def _measurement_scores(taken: list, vol_r: np.ndarray, diameter: np.ndarray, dataset: Path
                        ) -> dict[str, np.ndarray]:
    """Scores of each state (in ``taken``'s order: (track, scene, T_co, the estimate it took or None)) from the
    measurements its track took so far: the last one's pixels; the credit the paper's covariance model
    (tracker.config.CovarianceConfig's fit) predicts at the mean pixels of the last 10 (MSSD and VSD from the
    error over the diameter, MSPD from its projection, each threshold passed with a Rayleigh probability); the
    mean translation (over the diameter) and rotation residual of the state to its last 5; and each combined
    with the rotation volume ``vol_r``."""
    from posebop.layout import DatasetLayout
    from posebop.scene import read_camera_json
    from posecore.geometry import relative_rotation_angle
    from tracker.config import CovarianceConfig

    fx = read_camera_json(DatasetLayout(Path(dataset)).camera_json).fx
    cm = CovarianceConfig()
    last_px, mean_px, res_t, res_r = (np.full(len(taken), np.nan) for _ in range(4))
    history: dict[tuple[int, int], list[tuple[float, float, float]]] = {}  # (scene, track) -> (px, dt, dr)
    for i, (tid, sid, T_co, near) in enumerate(taken):
        h = history.setdefault((sid, tid), [])
        if near is not None:
            h.append((near[1], float(np.linalg.norm(near[0][:3, 3] - T_co[:3, 3])),
                      float(np.degrees(relative_rotation_angle(near[0][:3, :3], T_co[:3, :3])))))
        if h:
            last_px[i] = h[-1][0]
            mean_px[i] = np.mean([x[0] for x in h[-10:]])
            res_t[i] = np.mean([x[1] for x in h[-5:]]) / diameter[i]
            res_r[i] = np.mean([x[2] for x in h[-5:]])
    z = np.array([t[2][2, 3] for t in taken])
    px = np.nan_to_num(mean_px, nan=0.0)
    s_xy, s_z, s_r = (a * np.exp(-b * px) for a, b in ((cm.xy_a, cm.xy_b), (cm.z_a, cm.z_b), (cm.rot_a, cm.rot_b)))
    e_3d = np.sqrt(2 * s_xy**2 + s_z**2) + s_r * diameter / 2  # m
    e_px = fx / np.maximum(z, 0.05) * (np.sqrt(2) * s_xy + s_r * diameter / 2)
    passed = lambda th, e: 1.0 - np.exp(-0.5 * (th / np.maximum(e, 1e-12)) ** 2)  # noqa: E731
    c_3d = np.mean([passed(k * diameter, e_3d) for k in np.arange(1, 11) * 0.05], axis=0)
    c_px = np.mean([passed(k, e_px) for k in np.arange(5, 51, 5)], axis=0)
    predicted = (2 * c_3d + c_px) / 3
    inf = lambda a: np.where(np.isnan(a), np.inf, a)  # noqa: E731
    return {
        "pixels of the last measurement (most first)": -np.nan_to_num(last_px, nan=-np.inf),
        "predicted credit at the last 10 measurements' pixels (most first)": -predicted,
        "rotation volume x (1 - predicted credit)": vol_r * (1.0 + 1e-4 - predicted),
        "residual to the last 5 measurements, translation / diameter": inf(res_t),
        "residual to the last 5 measurements, rotation": inf(res_r),
        "rotation volume x (1 + rotation residual / 5 deg)": vol_r * (1.0 + inf(res_r) / 5.0),
    }


def ranking(dataset: Path, scenes: list[int], run: Path, recall: float, estimates: Path | None = None) -> dict:
    """The precision bound at ``recall`` with a run's outputs taken by each score of what a track holds (and,
    with ``estimates``, the run's input CSV, of the measurements it took), against the ceiling (taken by their
    credit bounds): how much of the ceiling a rule on that score could reach."""
    from poseeval.scoring import EvalSettings, credit_bounds

    ests, scores = _state_scores(run, dataset, scenes, estimates)
    st = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scenes), workers=1)
    bounds, n_targets = credit_bounds(Path(dataset), ests, st)
    best = np.argsort([-b[2] for b in bounds], kind="stable")
    return {"outputs": len(bounds), "ceiling": precision_in_order(bounds, n_targets, best, recall),
            "scores": {name: precision_in_order(bounds, n_targets, np.argsort(s, kind="stable"), recall)
                       for name, s in scores.items()}}


def ceiling(dataset: Path, scenes: list[int], source: Path, recalls: list[float]) -> dict:
    """:func:`precision_ceiling` of every output of a tracker run (``source`` .h5) or every estimate of a results
    file (``source`` .csv) on ``scenes``."""
    from poseeval.scoring import EvalSettings, credit_bounds

    source = Path(source)
    if source.suffix == ".h5":
        from research.protocol import object_radii
        from research.sweep import TrackOutputs

        ests = TrackOutputs.from_h5(source).subset(scenes).estimates(np.inf, np.inf, object_radii(dataset),
                                                                     suppress_duplicates=False)
    else:
        from posebop.results import read_results

        ests = [e for e in read_results(source)[0] if e.scene_id in set(scenes)]
    st = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scenes), workers=1)
    bounds, n_targets = credit_bounds(Path(dataset), ests, st)
    return precision_ceiling(bounds, n_targets, recalls)


def rivals(dataset: Path, scenes: list[int], run: Path, estimates: Path) -> dict:
    """The run's wrong outputs (valid states with no MSSD credit while their object has a valid instance in the
    image) by why they were output (see the module docstring); per (scene, object) their count and the per-frame
    estimates' wrong share there; ``mssd_gain``: the MSSD precision that taking, for each wrong output, the run's
    best credited state of that object in that image instead would add (an upper bound)."""
    from posebop.formats.tracks import iter_scenes
    from posebop.results import Estimate
    from posecore.geometry import invert, relative_rotation_angle
    from poseeval.scoring import EvalSettings, credit_bounds

    frame_px, has_px, rows = _estimates_by_image(estimates)
    ests, states = [], []  # states: (valid, confident, measurements so far, score, mean pixels of those)
    for sc in iter_scenes(Path(run), scenes):
        T_cw = {int(i): invert(T) for i, T in zip(sc.camera_im_id, sc.camera_T_wc, strict=True)}
        for tr in sc.tracks.values():
            n_meas = np.cumsum(np.asarray(tr.measured, dtype=bool))
            px_sum, px_n = 0.0, 0
            for j, im in enumerate(tr.im_id):
                T_co = T_cw[int(im)] @ tr.T_wo[j]
                near = _nearest(frame_px.get((sc.scene_id, int(im), tr.obj_id), []), T_co) if tr.measured[j] else None
                if near is not None:
                    px_sum += near[1]
                    px_n += 1
                ests.append(Estimate(sc.scene_id, int(im), tr.obj_id, 1.0, T_co))
                states.append((bool(tr.valid[j]), bool(tr.confident[j]), int(n_meas[j]), float(tr.score[j]),
                               px_sum / px_n if px_n else np.nan))
    per_frame = [e for e in rows if e.scene_id in set(scenes)]
    st = EvalSettings(visib_min=0.05, targets="all", scene_ids=tuple(scenes), workers=1, metrics=("mssd",))
    bounds, _ = credit_bounds(Path(dataset), ests + per_frame, st)
    run_b, frame_b = bounds[:len(ests)], bounds[len(ests):]
    frame_right = {key for key, _, b in frame_b if b > 0.0}  # (scene, image, object) with a credited estimate
    by_key: dict[tuple[int, int, int], list[int]] = {}
    for i, (key, _, _) in enumerate(run_b):
        by_key.setdefault(key, []).append(i)
    kinds: Counter = Counter()
    where: Counter = Counter()
    pixels: Counter = Counter()
    apart: list[float] = []  # deg, each wrong output to the best credited state left out
    gain = 0.0
    n_out = sum(s[0] for s in states)
    shown: Counter = Counter()  # outputs per (scene, object) with a valid instance of it in their image
    for i, ((key, n_inst, b), (valid, _, n_meas, score, px)) in enumerate(zip(run_b, states, strict=True)):
        if not valid or n_inst == 0:
            continue
        shown[key[0], key[2]] += 1
        # the confident states of that object there left out, the other way round from this output
        others = [k for k in by_key[key] if k != i and not states[k][0] and states[k][1]
                  and (run_b[k][2] > 0.0) == (b == 0.0)]
        if others and has_px:
            side_of = "wrong" if b == 0.0 else "credited"
            pixels[f"{side_of} outputs with a confident {'credited' if b == 0.0 else 'wrong'} state left out"] += 1
            pixels[f"{side_of} outputs: that state with more pixels"] += int(max(states[k][4] for k in others) > px)
        if b > 0.0:
            continue
        where[key[0], key[2]] += 1
        right = [k for k in by_key[key] if k != i and run_b[k][2] > 0.0 and not states[k][0]]
        if not right:
            kinds["no state of it there with credit that was not output" + (
                ", but a per-frame estimate with credit" if key in frame_right else "")] += 1
            continue
        k = max(right, key=lambda k: run_b[k][2])
        gain += run_b[k][2]
        apart.append(float(np.degrees(relative_rotation_angle(ests[k].T_co[:3, :3], ests[i].T_co[:3, :3]))))
        if not states[k][1]:
            kinds["a credited state there, not confident"] += 1
        elif states[k][2] < n_meas:
            kinds["a credited state there, confident, with fewer measurements"] += 1
        elif states[k][3] < score:
            kinds["a credited state there, confident, with as many measurements or more but a lower score"] += 1
        else:
            kinds["a credited state there, confident, with as many measurements and as high a score"] += 1
    wrong_frame: dict[tuple[int, int], list[int]] = {}
    for (key, n_inst, b) in frame_b:
        if n_inst:
            wrong_frame.setdefault((key[0], key[2]), []).append(int(b == 0.0))
    share = lambda v: float(np.mean(v)) if v else None  # noqa: E731
    objects = [{"scene_id": sid, "obj_id": obj, "wrong_outputs": n,
                "per_frame_estimates": len(wrong_frame.get((sid, obj), [])),
                "per_frame_wrong_share": share(wrong_frame.get((sid, obj)))}
               for (sid, obj), n in where.most_common()]
    # every (scene, object) with outputs or estimates: the tracker's wrong share beside the estimator's
    pairs = [{"scene_id": sid, "obj_id": obj, "outputs": shown[sid, obj], "wrong_outputs": where[sid, obj],
              "per_frame_estimates": len(wrong_frame.get((sid, obj), [])),
              "per_frame_wrong_share": share(wrong_frame.get((sid, obj)))}
             for sid, obj in sorted(set(shown) | set(wrong_frame))]
    return {"outputs": n_out, "wrong": sum(where.values()), "kinds": dict(kinds.most_common()),
            "objects": objects, "mssd_gain": gain / n_out if n_out else 0.0, "pixels": dict(pixels),
            "rotation_apart_deg": apart, "pairs": pairs, "split": _split_by_estimator(pairs, SPLIT_SHARE)}


SPLIT_SHARE = 0.25  # the per-frame wrong share that splits the (scene, object) pairs in rivals' summary


def _split_by_estimator(pairs: list[dict], at: float) -> dict[str, dict]:
    """The (scene, object) pairs with outputs, split by the per-frame wrong share there (below ``at``, at or
    above): per side the pairs, the tracker's wrong share of their outputs and the estimator's of its
    estimates."""
    out = {}
    for side, test in ((f"below {at:g}", lambda w: w < at), (f"{at:g} or more", lambda w: w >= at)):
        ps = [p for p in pairs if p["outputs"] and p["per_frame_wrong_share"] is not None
              and test(p["per_frame_wrong_share"])]
        n_out, n_est = sum(p["outputs"] for p in ps), sum(p["per_frame_estimates"] for p in ps)
        out[side] = {"pairs": len(ps),
                     "tracker_wrong_share": sum(p["wrong_outputs"] for p in ps) / n_out if n_out else None,
                     "per_frame_wrong_share": sum(p["per_frame_wrong_share"] * p["per_frame_estimates"]
                                                  for p in ps) / n_est if n_est else None}
    return out


def rivals_figure(res: dict, path: Path, title: str) -> Path:
    """Per (scene, object) of :func:`rivals`: the tracker's wrong share of its outputs against the per-frame
    estimator's wrong share of its estimates (marker area: outputs), with the diagonal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [p for p in res["pairs"] if p["outputs"] and p["per_frame_wrong_share"] is not None]
    fig, ax = plt.subplots(figsize=(6.0, 5.0))
    ax.plot([0, 1], [0, 1], ":", color="0.5", label="as often wrong as the estimator")
    ax.scatter([p["per_frame_wrong_share"] for p in pts], [p["wrong_outputs"] / p["outputs"] for p in pts],
               s=[max(4.0, p["outputs"] / 4) for p in pts], alpha=0.5, color="tab:red",
               label="(scene, object); area: the tracker's outputs")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("per-frame estimates of the object there with no MSSD credit (share)")
    ax.set_ylabel("tracker outputs of it with no MSSD credit (share)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    from research.pictures import save_figure

    return save_figure(fig, path)


def lookahead_estimates(dataset: Path, scenes: list[int], estimates: Path, config, lags: list[int]
                        ) -> dict[int, list]:
    """Per lag, the tracker's valid outputs (``config``, a TrackerConfig) with each measured state's pose as
    the smoother holds it ``lag`` frames later (or when it last held it, if the state left the horizon or the
    track ended before); outputs at frames without a measurement keep their extrapolated pose."""
    from posebop.layout import DatasetLayout
    from posebop.models import read_models_info
    from posebop.results import Estimate
    from posecore.geometry import invert
    from tracker.measurements import read_measurements
    from tracker.tracker import Tracker

    infos = read_models_info(DatasetLayout(Path(dataset)).models_dir / "models_info.json")
    frames_by_scene, _ = read_measurements(Path(dataset), Path(estimates), scene_ids=scenes)
    top = max(lags)
    out: dict[int, list] = {lag: [] for lag in lags}
    for sid, frames in frames_by_scene.items():
        tracker = Tracker(config, infos)
        frame_of = {fr.t: i for i, fr in enumerate(frames)}
        later: dict[tuple[int, float], dict[int, np.ndarray]] = {}  # (track, state time) -> lag -> T_wo
        outputs = []
        for i, fr in enumerate(frames):
            tracker.update(fr.t, fr.T_wc, fr.detections)
            for tid, states in tracker.window_poses().items():
                for t, T_wo in states:
                    lag = i - frame_of.get(t, i)
                    if lag <= top:
                        later.setdefault((tid, t), {})[lag] = T_wo
            T_cw = invert(fr.T_wc)
            outputs += [(fr, T_cw, s) for s in tracker.predict(fr.t) if s.valid]
        for fr, T_cw, s in outputs:
            held = later.get((s.track_id, s.t)) if s.t_last == s.t else None
            for lag in lags:
                T_wo = s.T_wo
                if held:
                    T_wo = held[max(k for k in held if k <= lag)]
                out[lag].append(Estimate(sid, fr.im_id, s.obj_id, s.score, T_cw @ T_wo, 0.0))
    return out


def lookahead(dataset: Path, scenes: list[int], estimates: Path, config, lags: list[int]) -> list[dict]:
    """AR and precision of :func:`lookahead_estimates` per lag (scored together, in this process)."""
    from research.sweep import recall_precision

    ests = lookahead_estimates(dataset, scenes, estimates, config, lags)
    scores = recall_precision(Path(dataset), [(f"lag{lag}", ests[lag]) for lag in lags], scenes, 1)
    return [{"lag": lag, "outputs": len(ests[lag]), "AR": r, "precision": p}
            for lag, (r, p) in zip(lags, scores, strict=True)]


def duplicates(dataset: Path, scenes: list[int], csv: Path, near: float = 0.02) -> tuple[Counter, list]:
    """Counts of the outputs of ``csv`` on ``scenes`` by kind (see the module docstring), and per duplicate
    (scene, image, object, its translation in the camera frame, m)."""
    from posebop.layout import DatasetLayout
    from posebop.results import read_results
    from posebop.scene import read_scene_gt, read_scene_gt_info

    lay = DatasetLayout(Path(dataset))
    rows = [e for e in read_results(Path(csv))[0] if e.scene_id in set(scenes)]
    by_image: dict[tuple[int, int], list] = {}
    for e in rows:
        by_image.setdefault((e.scene_id, e.im_id), []).append(e)
    kinds: Counter = Counter()
    dups: list = []
    for sid in scenes:
        gt, info = read_scene_gt(lay.scene_file(sid, "scene_gt.json")), read_scene_gt_info(
            lay.scene_file(sid, "scene_gt_info.json"))
        for im in gt:
            outs = by_image.get((sid, im), [])
            for obj in {e.obj_id for e in outs}:
                truth = [g.T_co[:3, 3] for g, i in zip(gt[im], info[im], strict=True)
                         if g.obj_id == obj and i.visib_fract >= 0.05]
                ts = [e.T_co[:3, 3] for e in outs if e.obj_id == obj]
                if not truth:
                    kinds["no visible instance of its object"] += len(ts)
                    continue
                err = [min(np.linalg.norm(t - g) for g in truth) for t in ts]
                for k, (t, e) in enumerate(zip(ts, err, strict=True)):
                    if e < near:
                        kinds["near an instance"] += 1
                    elif any(err[j] < near for j in range(len(ts)) if j != k):
                        kinds["duplicate: wrong, beside a right one"] += 1
                        dups.append((sid, im, obj, t, min(truth, key=lambda g, t=t: np.linalg.norm(t - g))))
                    else:
                        kinds["wrong and alone"] += 1
    return kinds, dups


def _duplicate_tracks(run: Path, dups: list) -> dict:
    """Measurement counts of the tracks behind ``dups`` (their translation in the camera frame matched to the
    run's track state at that frame), their distance to the instance (m) and the share along the camera ray."""
    from research.fronts import ProjectOutputs

    po = ProjectOutputs.from_h5(run, sorted({d[0] for d in dups}))
    n_meas, dist, along = [], [], []
    for sid, im, obj, t, g in dups:
        T_co, objs, _, _, _, n, _ = po.frames[(sid, im)]
        i = int(np.argmin(np.linalg.norm(T_co[:, :3, 3] - t, axis=1) + 1e9 * (objs != obj)))
        d = t - g
        n_meas.append(int(n[i]))
        dist.append(float(np.linalg.norm(d)))
        along.append(float(abs(d @ g) / np.linalg.norm(g) / np.linalg.norm(d)))
    return {"n_meas": n_meas, "distance": dist, "along_ray": along}


def build_parser() -> argparse.ArgumentParser:
    from posecore.cli import ArgumentParser, add_common_options, parse_scene_list

    ap = ArgumentParser(prog="python -m research.front_diagnostics", description=__doc__,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)

    def on_scenes(name: str) -> argparse.ArgumentParser:
        """A subcommand that reads a dataset's scenes: its DATASET and SCENES arguments."""
        sp = sub.add_parser(name)
        sp.add_argument("dataset", type=Path)
        sp.add_argument("scenes", type=parse_scene_list, help="scene ids: 0,1,2 or 3-9")
        return sp

    b = sub.add_parser("births")
    b.add_argument("run", type=Path)
    b.add_argument("--gate-t", type=float, default=0.1)
    b.add_argument("--gate-deg", type=float, default=10.0)
    c = on_scenes("credit")
    c.add_argument("csvs", type=Path, nargs="+")
    d = on_scenes("duplicates")
    d.add_argument("csv", type=Path)
    d.add_argument("--run", type=Path, default=None, help="the tracker run's .h5 behind CSV")
    d.add_argument("--near", type=float, default=0.02, help="m (default 0.02)")
    e = on_scenes("ceiling")
    e.add_argument("source", type=Path, help="a tracker run's .h5 (all its outputs) or a results CSV")
    e.add_argument("--recalls", type=float, nargs="+", default=[0.5], help="recalls to bound precision at")
    r = on_scenes("ranking")
    r.add_argument("run", type=Path, help="a tracker run's .h5")
    r.add_argument("--recall", type=float, required=True, help="the recall to bound precision at")
    r.add_argument("--estimates", type=Path, default=None,
                   help="the run's input CSV (with its sidecar): also scores from the measurements taken")
    v = on_scenes("rivals")
    v.add_argument("run", type=Path, help="a tracker run's .h5")
    v.add_argument("estimates", type=Path, help="the per-frame estimates the run took (results CSV)")
    v.add_argument("--top", type=int, default=8, help="(scene, object) pairs to list (default 8)")
    v.add_argument("--figure", type=Path, default=None,
                   help="PNG: per (scene, object) the tracker's wrong share against the estimator's")
    la = on_scenes("lookahead")
    la.add_argument("estimates", type=Path, help="the per-frame estimates to track (results CSV)")
    la.add_argument("--preset", required=True, help="the tracker preset (tracker presets lists them)")
    la.add_argument("--lags", type=int, nargs="+", default=[0, 5, 29], help="frames of look-ahead")
    add_common_options(ap)
    return ap


def _run(args: argparse.Namespace) -> int:
    from posecore.errors import UserError

    for name in ("dataset", "run", "source", "estimates", "csv"):
        path = getattr(args, name, None)
        if path is not None and not Path(path).exists():
            raise UserError(f"{path}: no such file or folder ({name})")
    for path in getattr(args, "csvs", None) or []:
        if not Path(path).is_file():
            raise UserError(f"{path}: no such file (csvs)")
    if args.what == "lookahead":
        from tracker.config import load_preset

        if min(args.lags) < 0:
            raise UserError(f"--lags: frames of look-ahead are 0 or more, got {min(args.lags)}")
        rows = lookahead(args.dataset, args.scenes, args.estimates, load_preset(args.preset), sorted(set(args.lags)))
        print("| look-ahead (frames) | outputs | recall (AR) | precision |\n|---|---|---|---|")
        for r in rows:
            print(f"| {r['lag']} | {r['outputs']} | {r['AR']:.4f} | {r['precision']:.4f} |")
        return 0
    if args.what == "rivals":
        if args.figure is not None:
            from posecore.cli import check_output_path

            check_output_path(args.figure, "--figure")
        res = rivals(args.dataset, args.scenes, args.run, args.estimates)
        print(f"{res['outputs']} outputs, {res['wrong']} wrong (no MSSD credit, a valid instance of their object in "
              f"the image: {res['wrong'] / max(res['outputs'], 1):.3f})")
        for k, n in res["kinds"].items():
            print(f"{n:6d}  {k}")
        print(f"a perfect choice among the run's states would add at most {res['mssd_gain']:.3f} MSSD precision")
        if res["rotation_apart_deg"]:
            q = np.percentile(res["rotation_apart_deg"], [10, 50, 90])
            print(f"rotation between a wrong output and that state: 10/50/90 % {q[0]:.0f} / {q[1]:.0f} / "
                  f"{q[2]:.0f} deg")
        if res["pixels"]:
            print("preferring the state whose measurements showed more pixels (mean over its measurements):")
            for k, n in sorted(res["pixels"].items()):
                print(f"{n:6d}  {k}")
        for o in res["objects"][:args.top]:
            share = "-" if o["per_frame_wrong_share"] is None else f"{o['per_frame_wrong_share']:.2f}"
            print(f"scene {o['scene_id']} object {o['obj_id']}: {o['wrong_outputs']} wrong outputs; per-frame "
                  f"estimates {o['per_frame_estimates']}, wrong share {share}")
        for side, v in res["split"].items():
            if v["pairs"]:
                print(f"(scene, object) pairs with the per-frame wrong share {side}: {v['pairs']}; wrong share of "
                      f"the tracker's outputs {v['tracker_wrong_share']:.3f}, of the estimates "
                      f"{v['per_frame_wrong_share']:.3f}")
        if args.figure is not None:
            scenes = ", ".join(map(str, args.scenes))
            print(rivals_figure(res, args.figure, f"{Path(args.dataset).name}, scenes {scenes}: {Path(args.run).name}"))
        return 0
    if args.what == "ranking":
        res = ranking(args.dataset, args.scenes, args.run, args.recall, args.estimates)
        fmt = lambda v: "out of reach" if v is None else f"{v:.3f}"  # noqa: E731
        print(f"{res['outputs']} outputs; precision bound at recall {args.recall:.3f}, taken by their credit "
              f"(the ceiling): {fmt(res['ceiling'])}")
        for name, v in res["scores"].items():
            print(f"  by {name}: {fmt(v)}")
        return 0
    if args.what == "ceiling":
        res = ceiling(args.dataset, args.scenes, args.source, args.recalls)
        print(f"{res['outputs']} outputs, {res['targets']} targets: at most recall {res['max_recall']:.3f}")
        for r, pt in res["points"].items():
            print(f"recall {r:.3f}: " + ("out of reach" if pt is None else
                                         f"at least {pt['outputs']} outputs, precision <= {pt['precision']:.3f}"))
        return 0
    if args.what == "duplicates":
        kinds, dups = duplicates(args.dataset, args.scenes, args.csv, args.near)
        print(f"{sum(kinds.values())} outputs")
        for k, n in kinds.most_common():
            print(f"{n:6d}  {k}")
        if args.run is not None and dups:
            st = _duplicate_tracks(args.run, dups)
            for key, unit in (("n_meas", ""), ("distance", " m"), ("along_ray", "")):
                q = np.percentile(st[key], [10, 50, 90])
                print(f"duplicates' {key}{unit}: 10/50/90 % {q[0]:.3g} / {q[1]:.3g} / {q[2]:.3g}")
        return 0
    if args.what == "births":
        kinds, angles = births(args.run, args.gate_t, args.gate_deg)
        print(f"{sum(kinds.values())} tracks")
        for k, n in kinds.most_common():
            print(f"{n:6d}  {k}")
        if angles:
            print(f"outside the rotation gate only: median angle {np.median(angles):.0f} deg, "
                  f"share over 150 deg {np.mean(np.asarray(angles) > 150):.2f}")
        return 0
    for r in credit(args.dataset, args.scenes, args.csvs):
        cells = [f"{m}: matched {v['matched']:.3f}, credit {v['credit']:.3f}, wrong {v['wrong']:.3f}, partial "
                 f"{v['partial']:.3f}" for m, v in ((m, r[m]) for m in ("mssd", "mspd"))]
        print(f"{r['file']}: AR {r['AR']:.3f}, precision {r['precision']:.3f} | " + " | ".join(cells))
    return 0


def main(argv: list[str] | None = None) -> int:
    from posecore.cli import run_cli

    return run_cli("front_diagnostics", build_parser(), argv, _run)


if __name__ == "__main__":
    sys.exit(main())
