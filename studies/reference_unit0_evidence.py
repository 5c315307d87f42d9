"""Why reference unit 0 of openhdemg's test recording stays at RoA 0.82: the evidence.

    python studies/reference_unit0_evidence.py      (decomposes the file: ~11 s on 2 free cores)

Decomposes the recording with the default parameters, takes our source of the unit matched to
reference unit 0 and asks what any re-classification of that source could achieve:
(1) the best single threshold on its peak heights, (2) the best threshold on heights normalised
by the moving median of the unit's discharge heights (an adaptive, per-unit, time-local threshold;
windows 1, 2, 4 s), (3) a spike-timing model that fills gaps longer than r times the local median
interval with the highest peak near the expected time, if above a fraction of the median height.
Prints the figures and one JSON line.
"""
from __future__ import annotations

import json

import numpy as np

from nmsctl.decomposition import Decomposer, match_units
from nmsctl.decomposition.agreement import rate_of_agreement
from nmsctl.decomposition.spikes import detect_peaks


def openhdemg_file():
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec("openhdemg")
    return Path(list(spec.submodule_search_locations)[0]) / "library" / "decomposed_test_files" / "otb_testfile.mat"


def fill_gaps(est, s, peaks, h, fs, ratio, frac, win=0.3):
    est = np.sort(est)
    med = np.median(s[est])
    out = list(est)
    isi = np.diff(est)
    for k in range(len(isi)):
        loc = np.median(isi[max(0, k - 5):k + 6])
        if ratio * loc < isi[k] < 0.5 * fs:
            n_miss = int(round(isi[k] / loc)) - 1
            for m in range(1, n_miss + 1):
                c = est[k] + m * isi[k] / (n_miss + 1)
                cand = (peaks > c - win * loc) & (peaks < c + win * loc)
                if cand.any():
                    i = np.flatnonzero(cand)[np.argmax(h[cand])]
                    if h[i] >= frac * med:
                        out.append(peaks[i])
    return np.unique(out)


def main():
    from nmsctl.io.emg import read_emg

    rec = read_emg(openhdemg_file())
    fs = rec.fs
    dec = Decomposer().fit(rec.emg, fs)
    est = [u.discharges for u in dec.units_]
    pairs, _ = match_units(rec.reference, est, fs)
    j = pairs[0][0]
    s = dec.sources_[j].astype(np.float64)
    ref = np.asarray(rec.reference[0])
    ours = est[j]
    ag = rate_of_agreement(ref, ours, fs)
    peaks = detect_peaks(s, int(round(0.02 * fs)))
    h = s[peaks]
    refl = ref + ag.lag
    is_ref = np.array([np.min(np.abs(refl - p)) <= 1 for p in peaks])
    acc = np.isin(peaks, ours)
    med = float(np.median(h[acc]))
    res = {"roa": ag.roa, "reference_discharges": len(ref), "ours": len(ours), "matched": ag.matched,
           "reference_not_at_a_peak": int(len(ref) - is_ref.sum()),
           "missed_reference_peak_heights_rel": sorted(np.round(h[is_ref & ~acc] / med, 2).tolist()),
           "other_peaks_above_0.2": int(np.sum(~is_ref & (h > 0.2 * med))),
           "other_peaks_above_0.3": int(np.sum(~is_ref & (h > 0.3 * med)))}
    best = max(rate_of_agreement(ref, peaks[h >= t], fs).roa for t in np.quantile(h, np.linspace(0.5, 0.999, 400)))
    res["best_global_threshold_roa"] = best
    for win in (1.0, 2.0, 4.0):
        loc = np.array([np.median(h[acc & (np.abs(peaks - p) <= win * fs)]) if np.any(acc & (np.abs(peaks - p) <= win * fs))
                        else np.nan for p in peaks])
        hn = np.nan_to_num(h / loc)
        res[f"best_local_threshold_roa_{win:g}s"] = max(rate_of_agreement(ref, peaks[hn >= t], fs).roa
                                                        for t in np.linspace(0.1, 0.9, 81))
    res["gap_filling"] = {f"r{r}_f{f}": rate_of_agreement(ref, fill_gaps(ours, s, peaks, h, fs, r, f), fs).roa
                          for r in (1.5, 1.7, 1.9) for f in (0.15, 0.2, 0.3)}
    for k, v in res.items():
        print(f"{k}: {v}")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
