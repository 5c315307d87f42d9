"""Accuracy curves of ``nmsctl decompose`` next to muniverse-emg's CBSS and upper bound.

Sensitivity, precision and RoA against SNR, pool size, MUAP similarity and recording length, on
the same signals for every decomposer.

    nice python benchmarks/bench_decompose_curves.py [--axes snr,pool,similarity,length]
        [--seeds 401 402] [--cbss snr] [--simulator own|external] [--muaps FILE.npz]

Simulators:

* ``own``: ``nmsctl.simulate.simulate_hdemg`` in the issue's conditions (8 x 8 grid, 10 mm,
  2048 Hz, trapezoid, band-limited 20-500 Hz noise). The seeds here (401...) are not those
  the defaults were chosen on (studies/search_variants.py uses 201-206).
* ``external``: MUAPs of another simulator (an .npz with ``muaps``: units x 64 channels x
  samples on an 8 x 8 grid, e.g. MyoGen's cylindrical volume conductor written by
  ``studies/myogen_muaps.py``) driven by nmsctl's Fuglevand pool, with the same noise.

Peers on the same signals: muniverse-emg's ``FastIcaCBSS`` (its defaults; accepted = its own
peel-off criterion SIL >= 0.9 and CoV ISI <= 0.35, duplicates not removed) where ``--cbss``
names the axis, and ``UpperBoundCBSS`` (given the true MUAPs: the filter a method that knew
them would use) everywhere. Sensitivity: true units with RoA >= 0.9 (tolerance 0.5 ms, best lag
within 50 ms); precision: accepted units with RoA >= 0.9 to a true unit. Every case is cached
per condition in ``$NMSCTL_BENCH_CACHE`` (default /tmp/nmsctl_bench_cache), outside git. The
last line is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

CACHE = Path(os.environ.get("NMSCTL_BENCH_CACHE", "/tmp/nmsctl_bench_cache"))
FS = 2048.0
BASE = {"snr": 20.0, "n_units": 30, "level": 0.5, "lateral_spread": 1.0, "duration": 20.0}
AXES = {
    "snr": [("snr", v) for v in (5.0, 10.0, 15.0, 20.0, 30.0)],
    "pool": [("n_units", v) for v in (12, 30, 50)],  # about 10, 27, 40 active at level 0.5
    "similarity": [("lateral_spread", v) for v in (1.0, 0.5, 0.25)],
    "length": [("duration", v) for v in (10.0, 20.0, 40.0)],
}


def _cached(key, fn):
    CACHE.mkdir(parents=True, exist_ok=True)
    p = CACHE / f"{key}.json"
    if p.is_file():
        return json.loads(p.read_text())
    out = fn()
    tmp = p.with_suffix(".tmp")
    tmp.write_text(json.dumps(out))
    tmp.replace(p)
    return out


def own_recording(cond, seed):
    """Our simulator in the condition: (EMG samples x channels, true discharges, true MUAPs)."""
    from nmsctl.simulate import simulate_hdemg

    sim = simulate_hdemg(cond["duration"], FS, grid="GR10MM0808", n_units=int(cond["n_units"]), level=cond["level"],
                         snr_db=cond["snr"], seed=seed, noise_band=(20.0, 500.0),
                         lateral_spread=cond["lateral_spread"], ramp_s=min(2.0, cond["duration"] / 5))
    act = sim.active_units
    return sim.emg, [sim.discharges[i] for i in act], sim.muaps[act]


def external_recording(cond, seed, muap_file):
    """Make a recording from another simulator's MUAPs, nmsctl's Fuglevand pool and band-limited noise."""
    from scipy.signal import butter, sosfiltfilt

    from nmsctl.simulate.hdemg import motor_neuron_pool, trapezoid

    z = np.load(muap_file)
    all_muaps = np.asarray(z["muaps"], dtype=np.float64)  # units x channels x samples, onset at the middle
    rng = np.random.default_rng(seed)
    n_units = min(int(cond["n_units"]), len(all_muaps))
    # recruitment order follows MUAP size (large units late), as in the pool model
    size = np.ptp(all_muaps, axis=2).max(axis=1)
    pick = np.sort(rng.choice(len(all_muaps), n_units, replace=False))
    pick = pick[np.argsort(size[pick])]
    muaps = all_muaps[pick]
    n = int(round(cond["duration"] * FS))
    e = trapezoid(cond["duration"], FS, cond["level"], min(2.0, cond["duration"] / 5))
    times, _ = motor_neuron_pool(e, FS, n_units, rng)
    L = muaps.shape[2]
    onset = L // 2
    emg = np.zeros((muaps.shape[1], n + L))
    truth = []
    for i, ts in enumerate(times):
        s = np.rint(ts * FS).astype(np.int64)
        s = s[(s >= onset) & (s < n)]
        truth.append(s)
        for t in s:
            emg[:, t - onset:t - onset + L] += muaps[i]
    emg = emg[:, :n]
    p = float(np.mean(emg ** 2))
    noise = rng.standard_normal(emg.shape)
    noise = sosfiltfilt(butter(4, [20.0, 500.0], btype="bandpass", fs=FS, output="sos"), noise, axis=1)
    emg += np.sqrt(p / 10 ** (cond["snr"] / 10)) * noise / np.sqrt(np.mean(noise ** 2))
    act = [i for i, t in enumerate(truth) if len(t) >= 10]
    return emg.T.astype(np.float32), [truth[i] for i in act], muaps[act]


def _score(truth, trains):
    from nmsctl.decomposition import match_units

    if not trains:
        return {"sensitivity": 0.0, "precision": None, "n_accepted": 0, "median_roa_found": None}
    _, mat = match_units(truth, trains, FS)
    best = mat.max(axis=1)
    return {"sensitivity": round(float(np.mean(best >= 0.9)), 4),
            "precision": round(float(np.mean(mat.max(axis=0) >= 0.9)), 4), "n_accepted": len(trains),
            "median_roa_found": round(float(np.median(best[best >= 0.9])), 4) if (best >= 0.9).any() else None,
            "best_roa": [round(float(v), 3) for v in best]}


def run_nmsctl(emg, truth):
    """Run nmsctl with its defaults (one BLAS thread) and score it."""
    from nmsctl.decomposition import Decomposer

    t0 = time.perf_counter()
    d = Decomposer(n_threads=1).fit(emg, FS)
    out = _score(truth, d.discharges_)
    out.update(wall_s=round(time.perf_counter() - t0, 2), sil=[round(u.sil, 3) for u in d.units_],
               n_candidates=d.n_candidates_)
    return out


def run_upper_bound(emg, truth, muaps):
    """Run muniverse's UpperBoundCBSS given the true MUAPs: the sensitivity of its filters."""
    from muniverse.algorithms.upperbound import UpperBoundCBSS

    t0 = time.perf_counter()
    spikes, _, scores = UpperBoundCBSS(verbose=False).fit_predict(np.ascontiguousarray(emg.T, dtype=np.float64),
                                                                 np.asarray(muaps, dtype=np.float64), FS)
    trains = [spikes.loc[spikes.unit_id == i, "sample"].to_numpy().astype(np.int64) for i in range(len(muaps))]
    sens = [_score([t], [tr])["sensitivity"] if len(tr) else 0.0 for t, tr in zip(truth, trains, strict=True)]
    return {"sensitivity": round(float(np.mean(sens)), 4), "wall_s": round(time.perf_counter() - t0, 2),
            "sil": [round(float(v), 3) for v in scores["sil"]]}


def run_cbss(emg, truth):
    """Run muniverse's FastIcaCBSS (defaults); its units by its own peel-off criterion, scored."""
    from muniverse.algorithms.cbss import FastIcaCBSS

    t0 = time.perf_counter()
    spikes, _, scores = FastIcaCBSS(verbose=False).fit_predict(np.ascontiguousarray(emg.T, dtype=np.float64), FS)
    sil, cov = np.asarray(scores["sil"], float), np.asarray(scores["cov_isi"], float)
    trains = []
    for u, g in spikes.groupby("unit_id"):
        u = int(u)
        if len(g) >= 10 and sil[u] >= 0.9 and cov[u] <= 0.35:
            trains.append(g["sample"].to_numpy().astype(np.int64))
    out = _score(truth, trains)
    out.update(wall_s=round(time.perf_counter() - t0, 2), candidates=len(sil))
    return out


class _Lazy:
    """A recording made on first use (not at all when every result of its condition is cached)."""

    def __init__(self, fn, *args):
        self.fn, self.args, self.value = fn, args, None

    def __call__(self):
        if self.value is None:
            self.value = self.fn(*self.args)
        return self.value


def _mean(values):
    v = [x for x in values if x is not None]
    return sum(v) / len(v) if v else None


def _fmt(x, nd=2):
    return "–" if x is None else f"{x:.{nd}f}"


def _markdown(results):
    """One Markdown table per axis: means over the seeds of each point."""
    names = {"snr": ("snr", "SNR (dB)"), "pool": ("n_units", "pool (units)"),
             "similarity": ("lateral_spread", "lateral spread"), "length": ("duration", "length (s)")}
    for axis, rows in results["axes"].items():
        key, label = names[axis]
        print(f"\n{results['simulator']} simulator, {label}:\n")
        print(f"| {label} | active | seeds | nmsctl sensitivity | nmsctl precision | nmsctl median RoA | "
              "upper bound sensitivity | CBSS sensitivity | CBSS precision | nmsctl s | CBSS s |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for value in dict.fromkeys(r[key] for r in rows):
            rs = [r for r in rows if r[key] == value]
            cb = [r["cbss"] for r in rs if "cbss" in r]
            print(f"| {value:g} | {_fmt(_mean([r['n_active'] for r in rs]), 0)} | {len(rs)} | "
                  f"{_fmt(_mean([r['nmsctl']['sensitivity'] for r in rs]))} | "
                  f"{_fmt(_mean([r['nmsctl']['precision'] for r in rs]))} | "
                  f"{_fmt(_mean([r['nmsctl'].get('median_roa_found') for r in rs]), 3)} | "
                  f"{_fmt(_mean([r['upper_bound']['sensitivity'] for r in rs]))} | "
                  f"{_fmt(_mean([c['sensitivity'] for c in cb]))} | {_fmt(_mean([c['precision'] for c in cb]))} | "
                  f"{_fmt(_mean([r['nmsctl']['wall_s'] for r in rs]), 0)} | {_fmt(_mean([c['wall_s'] for c in cb]), 0)} |")


def main(argv=None):
    """Run the axes, print one line per case, the Markdown tables and the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--axes", default="snr,pool,similarity,length")
    ap.add_argument("--seeds", type=int, nargs="+", default=[401, 402])
    ap.add_argument("--cbss", default="snr", help="axes on which muniverse's CBSS also runs (slow), comma-separated, or none")
    ap.add_argument("--cbss-seeds", type=int, default=1, help="how many of the seeds CBSS runs on")
    ap.add_argument("--cbss-snr", type=float, nargs="*", default=[], help="only at these SNRs (default: all)")
    ap.add_argument("--seeds-for", default="snr", help="axes that run every seed; the others run the first only")
    ap.add_argument("--simulator", choices=["own", "external"], default="own")
    ap.add_argument("--muaps", default=None, help="the external simulator's MUAPs (.npz)")
    ap.add_argument("--tag", default="", help="added to the cache keys (e.g. the code version)")
    ap.add_argument("--no-upper-bound", action="store_true", help="nmsctl only (e.g. another commit, --tag)")
    a = ap.parse_args(argv)
    if a.simulator == "external" and not a.muaps:
        ap.error("--simulator external needs --muaps FILE.npz")
    cbss_axes = set() if a.cbss == "none" else set(a.cbss.split(","))
    results = {"simulator": a.simulator, "load_1min_start": round(os.getloadavg()[0], 2), "axes": {}}
    for axis in a.axes.split(","):
        rows = []
        for name, value in AXES[axis]:
            cond = {**BASE, name: value}
            seeds = a.seeds if axis in a.seeds_for.split(",") else a.seeds[:1]
            for k, seed in enumerate(seeds):
                # one key per condition (the base point is shared by every axis)
                key = (f"{a.simulator}{a.tag}_snr{cond['snr']:g}_n{cond['n_units']:g}_lat{cond['lateral_spread']:g}"
                       f"_d{cond['duration']:g}_s{seed}")
                peer_key = key.replace(a.tag, "", 1) if a.tag else key  # the peers do not depend on nmsctl's code

                rec = _Lazy(own_recording, cond, seed) if a.simulator == "own" else \
                    _Lazy(external_recording, cond, seed, a.muaps)
                row = {"axis": axis, name: value, "seed": seed,
                       "nmsctl": _cached(key + "_nmsctl", lambda r=rec: run_nmsctl(*r()[:2])),
                       "upper_bound": {"sensitivity": None} if a.no_upper_bound else
                       _cached(peer_key + "_ub", lambda r=rec: run_upper_bound(*r()))}
                if axis in cbss_axes and k < a.cbss_seeds and (not a.cbss_snr or cond["snr"] in a.cbss_snr):
                    row["cbss"] = _cached(peer_key + "_cbss", lambda r=rec: run_cbss(*r()[:2]))
                row["n_active"] = len(row["nmsctl"]["best_roa"]) if "best_roa" in row["nmsctl"] else None
                rows.append(row)
                n, u = row["nmsctl"], row["upper_bound"]
                c = row.get("cbss")
                print(f"{axis:10s} {name}={value:<6g} seed {seed}: active {row['n_active']}, nmsctl sens "
                      f"{n['sensitivity']:.2f} prec {n['precision'] if n['precision'] is None else round(n['precision'], 2)} "
                      f"({n['n_accepted']} acc, {n['wall_s']} s) | upper bound {_fmt(u['sensitivity'])}"
                      + (f" | CBSS sens {c['sensitivity']:.2f} prec {c['precision']} ({c['wall_s']} s)" if c else ""),
                      flush=True)
        results["axes"][axis] = rows
    results["load_1min_end"] = round(os.getloadavg()[0], 2)
    _markdown(results)
    print(json.dumps(results))
    return results


if __name__ == "__main__":
    main()
