"""Validation of ``nmsctl analyze track`` on simulated pairs of recordings of the same units.

    nice python studies/tracking_validation.py

Each pair: the same motor units (``units_seed``) recorded twice with different discharges and
noise (``seed``, ``noise_seed``), the second grid moved by 0 or 1 electrode along or
across the fibres (or both), at 20 or 10 dB. Both recordings are decomposed with the
defaults; a decoded unit is identified with the true unit it agrees with best in its own
recording (when at RoA >= 0.5). A tracked pair is correct when both of its units are the same true unit. Matching
sensitivity = correct pairs / true units decoded in both recordings; precision = correct pairs
/ pairs reported. Last line: one JSON object.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import CACHE, own_simulation  # noqa: E402

IED = 10.0  # GR10MM0808
PAIRS = [  # (units_seed, snr, (along, across) offset in electrodes)
    (301, 20.0, (0.0, 0.0)), (302, 20.0, (1.0, 0.0)), (303, 20.0, (0.0, 1.0)), (304, 20.0, (1.0, 1.0)),
    (306, 10.0, (1.0, 0.0)), (308, 10.0, (1.0, 1.0)),
]


def decode(units_seed, snr, offset, session):
    """Decomposition of one session; returns (templates, layout, identities, n_units)."""
    from nmsctl.decomposition import Decomposer, match_units

    key = CACHE / f"track2_{units_seed}_{snr:g}_{offset[0]:g}_{offset[1]:g}_{session}.npz"
    if key.is_file():
        z = np.load(key)
        return z["templates"], z["layout"], z["ident"]
    sim = own_simulation(units_seed * 10 + session, snr, n_units=30, level=0.5, units_seed=units_seed,
                         noise_seed=units_seed * 100 + session,
                         grid_offset_mm=(offset[0] * IED, offset[1] * IED) if session else (0.0, 0.0))
    d = Decomposer(n_threads=1).fit(sim.emg, sim.fs)
    truth = [sim.discharges[i] for i in range(len(sim.discharges))]
    # identity of a decoded unit: the true unit it agrees with best, when at RoA >= 0.5 (a unit
    # decoded less accurately in one session is still the same unit for tracking); -1 otherwise
    ident = np.full(len(d.units_), -1)
    if d.units_:
        _, mat = match_units(truth, d.discharges_, sim.fs)
        for j in range(mat.shape[1]):
            i = int(np.argmax(mat[:, j]))
            if mat[i, j] >= 0.5:
                ident[j] = i
    CACHE.mkdir(parents=True, exist_ok=True)
    np.savez(key, templates=d.templates_, layout=sim.grid.layout, ident=ident)
    return d.templates_, sim.grid.layout, ident


def main():
    from nmsctl.analysis.tracking import (
        grid_templates,
        match_by_similarity,
        similarity_matrix,
    )

    rows = []
    for units_seed, snr, off in PAIRS:
        ta, la, ia = decode(units_seed, snr, off, 0)
        tb, lb, ib = decode(units_seed, snr, off, 1)
        ga, gb = grid_templates(ta, la), grid_templates(tb, lb)
        both = set(ia[ia >= 0]) & set(ib[ib >= 0])
        for thr, common in ((0.7, True), (0.8, True), (0.9, True), (0.8, False)):
            sim, _, _ = similarity_matrix(ga, gb, max_shift=1, max_lag=20, common_shift=common)
            pairs = match_by_similarity(sim, thr)
            correct = sum(1 for i, j in pairs if ia[i] >= 0 and ia[i] == ib[j])
            # pairs whose units are both unidentified (not at RoA >= 0.9 with any true unit) are not judged
            judged = [(i, j) for i, j in pairs if ia[i] >= 0 or ib[j] >= 0]
            rows.append({"units_seed": units_seed, "snr": snr, "offset_electrodes": list(off), "threshold": thr,
                         "shift": "common" if common else "per pair",
                         "units_a": len(ia), "units_b": len(ib), "true_in_both": len(both), "pairs": len(pairs),
                         "judged": len(judged), "correct": correct,
                         "sensitivity": correct / len(both) if both else float("nan"),
                         "precision": correct / len(judged) if judged else float("nan")})
            r = rows[-1]
            print(f"{units_seed} {snr:4.0f} dB offset {off} thr {thr} {r['shift']}: "
                  f"{r['units_a']}/{r['units_b']} units, "
                  f"{r['true_in_both']} true in both, {r['pairs']} pairs, {correct} correct -> sensitivity "
                  f"{r['sensitivity']:.2f} precision {r['precision']:.2f}", flush=True)
    summary = {}
    for thr, shift in ((0.7, "common"), (0.8, "common"), (0.9, "common"), (0.8, "per pair")):
        rs = [r for r in rows if r["threshold"] == thr and r["shift"] == shift]
        c, b, j = (sum(r[k] for r in rs) for k in ("correct", "true_in_both", "judged"))
        summary[f"{thr} {shift}"] = {"sensitivity": c / b, "precision": c / j if j else float("nan"), "correct": c,
                             "true_in_both": b, "judged": j}
    print(json.dumps({"rows": rows, "summary": summary}))


if __name__ == "__main__":
    main()
