"""Does an operating point hold on unseen scenes? Every published row's figures on the tuning scenes beside the
held-out ones (the first measurement seed, on which the row was chosen), and a flag with the measured reason
where a figure moves by more than ``TOLERANCE``: the per-frame estimates' own shift between the two scene sets
(the scenes differ in difficulty), and whether the row's gain over per-frame holds."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

TOLERANCE = 0.03  # largest change from the tuning to the held-out figure a row may show unflagged


def holdout_rows(result: Mapping) -> list[dict]:
    """Per row of one dataset's result: tuning and held-out (recall, precision), the per-frame shift, the gains
    over per-frame on each scene set, and the flag (None when both figures hold within ``TOLERANCE``)."""
    pf_t = result["per_frame_tune"]
    seed0 = result["per_seed"][0]
    pf_h = seed0["per-frame"]
    out = []
    for row in result["rows"]:
        tune, held = row["tuning"], seed0.get(row["tag"])
        if held is None:
            continue
        moved = {m: held[m] - tune[m] for m in ("recall", "precision")}
        shift = {m: pf_h[m] - pf_t[m] for m in moved}
        gain_change = {m: moved[m] - shift[m] for m in moved}  # held-out gain minus tuning gain
        flag = None
        bad = [m for m in moved if abs(moved[m]) > TOLERANCE]
        if bad:
            held_gain = all(abs(gain_change[m]) <= TOLERANCE for m in bad)
            flag = "; ".join(f"{m} {moved[m]:+.3f}" for m in bad) + (
                ": the per-frame estimates shift by " + ", ".join(f"{shift[m]:+.3f}" for m in bad)
                + (" between the scene sets and the gain over them holds" if held_gain else
                   " between the scene sets, the gain over them changes by "
                   + ", ".join(f"{gain_change[m]:+.3f}" for m in bad)))
        out.append({"label": row["label"], "tuning": tune, "held_out": {m: held[m] for m in moved},
                    "per_frame_shift": shift, "gain_change": gain_change, "flag": flag})
    return out


def holdout_markdown(results: Sequence[Mapping]) -> list[str]:
    """The section of the experiments page: one table per estimator and dataset."""
    lines = ["## Tuning against held-out scenes", "",
             "Each row's recall / precision on the tuning scenes it was chosen on and on the held-out scenes "
             f"(first measurement seed), and what moved by more than {TOLERANCE}: the per-frame estimates' own "
             "shift between the scene sets, and whether the row's gain over per-frame holds (within the same "
             "tolerance).", ""]
    for r in results:
        pf_t, pf_h = r["per_frame_tune"], r["per_seed"][0]["per-frame"]
        lines += [f"{r['estimator']} on {r['dataset']} (per-frame: tuning {pf_t['recall']:.3f} / "
                  f"{pf_t['precision']:.3f}, held-out {pf_h['recall']:.3f} / {pf_h['precision']:.3f}):", "",
                  "| row | tuning | held-out | gain change (recall / precision) | flag |", "|---|---|---|---|---|"]
        for h in holdout_rows(r):
            t, o, g = h["tuning"], h["held_out"], h["gain_change"]
            lines.append(f"| {h['label']} | {t['recall']:.3f} / {t['precision']:.3f} | {o['recall']:.3f} / "
                         f"{o['precision']:.3f} | {g['recall']:+.3f} / {g['precision']:+.3f} | {h['flag'] or '-'} |")
        lines.append("")
    return lines
