"""The ablation of the authors-oracle comparison: the candidate levers of both trackers, each a full
output-threshold sweep on the tuning scenes, and the rule that picks the project's candidate for the held-out
scenes.

A row: ``tracker`` (``authors`` / ``project``), ``label``, ``preset`` (project), ``camera`` (``measured`` /
``true``), ``run`` (changes that need a new run: their ``GlobalParams`` fields, or the project's
{section: {key: value}}) and ``output`` (another output rule on the same run: ``min_meas`` (an int, or a list
whose sweeps are pooled into one front), ``support`` (k, w), ``suppress``, ``line_of_sight`` (the project's
``output.suppress_line_of_sight``), ``reject_overlaps``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from research.fronts import precision_at_recall

# the confirmation counts whose sweeps a pooled row joins (min_meas is an output-rule parameter like the
# thresholds: its sweep is part of the front)
POOLED_MIN_MEAS = [0, 2, 5, 10, 15, 20]
LOOSE_TWIST = {"init_velocity_sigma_t": 10.0, "init_velocity_sigma_r": 10.0}  # the authors' new-track prior
# the noise of SynthHOPEDynamic's measured camera poses (synth_hope_dynamic.yaml, camera.trajectory.measured_noise:
# 1 mm, 0.1 deg per axis), as tracker camera sigmas (m, rad); the tracker's default assumes 0.5 mm, 0.5 mrad
DATASET_CAMERA_NOISE = {"sigma_t": 0.001, "sigma_r": 0.001745}
# same-label tracks whose centres lie within half a bounding-sphere radius of one line of sight: duplicates (a
# gross depth error starts a track on the true one's view ray, farther from it than the 3D radius)
LINE_OF_SIGHT = 0.5


def _authors_rows() -> list[dict]:
    return [
        {"tracker": "authors", "label": "their settings (gate 10 deg, overlap 0.05 m, track age 1 s)"},
        {"tracker": "authors", "label": f"output after {'/'.join(map(str, POOLED_MIN_MEAS))} measurements, pooled",
         "output": {"min_meas": POOLED_MIN_MEAS}},
    ]


def ablation_rows(model: str, presets: Mapping[str, Sequence[str]]) -> list[dict]:
    """The candidates of the ablation, per tracker (``presets``: model -> the project's (recall, precision)
    presets). The first row of each tracker is its own reference setting."""
    ref = presets[model][0]
    pooled = f"output after {'/'.join(map(str, POOLED_MIN_MEAS))} measurements, pooled"
    velocity = model == "const-velocity"

    def p(label: str, **kw) -> dict:
        return {"tracker": "project", "label": label, "preset": ref, **kw}

    from tracker.config import load_preset

    gate = load_preset(ref).association.gate_r_deg
    rows = [
        p(f"{ref} settings (rotation gate {gate:g} deg)"),
        p("output after 5 measurements", output={"min_meas": 5}),
        p("output after 10 measurements", output={"min_meas": 10}),
        p(pooled, output={"min_meas": POOLED_MIN_MEAS}),
        p("support: measured in the last 0.1 s", output={"support": (1, 0.1)}),
        p("established tracks assigned first (5 measurements)", run={"association": {"established_min_meas": 5}}),
        p("smoother horizon 10 states", run={"graph": {"horizon": 10}}),
    ]
    pool = {"min_meas": POOLED_MIN_MEAS}
    rows += [
        p(f"no same-label suppression, {pooled}", output={**pool, "suppress": False}),
        p(f"rotation gate 10 deg (the authors'), {pooled}", run={"association": {"gate_r_deg": 10.0}}, output=pool),
        p(f"rotation gate 20 deg, {pooled}", run={"association": {"gate_r_deg": 20.0}}, output=pool),
        p(f"translation gate 0.05 m, {pooled}", run={"association": {"gate_t": 0.05}}, output=pool),
        p(f"true camera poses, {pooled}", camera="true", output=pool),
    ]
    if velocity:
        twist = {"motion": LOOSE_TWIST}
        rows += [
            p("initial twist sigma 10 m/s, 10 rad/s (the authors' prior)", run=twist),
            p(f"initial twist sigma 10, {pooled}", run=twist, output=pool),
            p(f"motion noise 1 / 2 (the precision preset's), {pooled}",
              run={"motion": {"accel_noise_t": 1.0, "accel_noise_r": 2.0}}, output=pool),
            p(f"motion noise 0.03 / 0.3, {pooled}",
              run={"motion": {"accel_noise_t": 0.03, "accel_noise_r": 0.3}}, output=pool),
            p(f"rotation gate 10 deg, initial twist sigma 10, {pooled}",
              run={"association": {"gate_r_deg": 10.0}, "motion": LOOSE_TWIST}, output=pool),
            p(f"camera sigmas 1 mm / 0.1 deg (the measured camera's noise), {pooled}",
              run={"camera": DATASET_CAMERA_NOISE}, output=pool),
            p(f"camera sigmas 1 mm / 0.1 deg, rotation gate 20 deg, {pooled}",
              run={"camera": DATASET_CAMERA_NOISE, "association": {"gate_r_deg": 20.0}}, output=pool),
        ]
    sight = {**pool, "line_of_sight": LINE_OF_SIGHT}
    rows += [p(f"tracks on one line of sight suppressed, {pooled}", output=sight)]
    if velocity:
        rows += [
            p(f"camera sigmas 1 mm / 0.1 deg, tracks on one line of sight suppressed, {pooled}",
              run={"camera": DATASET_CAMERA_NOISE}, output=sight),
            p(f"camera sigmas 1 mm / 0.1 deg, rotation gate 20 deg, tracks on one line of sight suppressed, {pooled}",
              run={"camera": DATASET_CAMERA_NOISE, "association": {"gate_r_deg": 20.0}}, output=sight),
        ]
    return _authors_rows() + rows


def pooled_row(model: str, presets: Mapping[str, Sequence[str]], counts: Sequence[int] = tuple(POOLED_MIN_MEAS)
               ) -> dict:
    """``model``'s recall preset with the confirmation counts ``counts`` pooled (those of the ablation's pooled
    rows) and same-label tracks on one line of sight suppressed: the held-out candidate of a dataset without an
    ablation (the line-of-sight rule lay at or above the plain front on SynthHOPEStatic's tuning scenes at every
    recall; pooling more counts can only add points to a front)."""
    return {"tracker": "project", "label": f"tracks on one line of sight suppressed, output after "
                                           f"{'/'.join(map(str, counts))} measurements, pooled",
            "preset": presets[model][0], "output": {"min_meas": list(counts), "line_of_sight": LINE_OF_SIGHT}}


def front_levels(per_frame_recall: float) -> list[float]:
    """The recall levels a front is compared at: from the per-frame recall - 0.10 up, every 0.02 for 0.24."""
    return [round(per_frame_recall - 0.10 + 0.02 * i, 3) for i in range(13)]


def front_score(front: Sequence[Sequence[float]], levels: Sequence[float]) -> float:
    """Mean over ``levels`` of the front's best precision at recall >= the level (0 where it does not reach
    it): how high a front lies over the whole range the comparison reads, not at one recall only."""
    from research.operating_point import OperatingPoint

    pts = [OperatingPoint(f[2], f[3], f[0], f[1]) for f in front]
    return sum(precision_at_recall(pts, r) or 0.0 for r in levels) / max(len(levels), 1)


def best_candidate(abl: Mapping) -> dict | None:
    """The project candidate of an ablation whose front lies highest over the compared recall range
    (:func:`front_score`; ties: the higher precision at the per-frame recall), its camera input the measured
    one; None when none has a front there."""
    levels = front_levels(abl["per_frame"]["recall"]) if "per_frame" in abl else []
    rows = [r for r in abl["rows"] if r["tracker"] == "project" and r.get("camera", "measured") == "measured"
            and r["precision_at_per_frame_recall"] is not None]
    if not rows:
        return None
    best = max(rows, key=lambda r: (front_score(r["front"], levels), r["precision_at_per_frame_recall"]))
    return {k: v for k, v in best.items() if k not in ("front", "precision_at_per_frame_recall",
                                                          "recall_at_per_frame_precision")}
