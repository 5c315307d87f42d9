"""Why are units missed? Per true unit: found or not, and whether a linear filter could find it.

    nice python studies/diagnose_missed.py [--seeds 101 102] [--snr 20 10]

For every condition the decomposer runs with its defaults; for every true unit the CKC oracle
(spike-triggered vector at the true discharges) gives the SIL and RoA a filter could reach.
A missed unit with a high oracle SIL is a search failure, one with a low oracle SIL is not
separable. Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import oracle, own_simulation, score, whitened  # noqa: E402


def run(seed, snr, params):
    from nmsctl.decomposition import Decomposer

    sim = own_simulation(seed, snr)
    truth = [sim.discharges[i] for i in sim.active_units]
    t0 = time.perf_counter()
    d = Decomposer(n_threads=1, **params).fit(sim.emg, sim.fs)
    wall = time.perf_counter() - t0
    sc = score(truth, d.discharges_, sim.fs)
    Z, R, _ = whitened(sim.emg, sim.fs)
    orc = oracle(Z, truth, sim.fs)
    return {"seed": seed, "snr": snr, "n_active": len(truth), "accepted": len(d.units_), "n_candidates": d.n_candidates_,
            "wall_s": round(wall, 1), **sc, "oracle": orc,
            "amp_uv": [round(float(sim.amplitude_uv[i]), 1) for i in sim.active_units],
            "depth_mm": [round(float(sim.depth_mm[i]), 1) for i in sim.active_units],
            "p2p_uv": [round(float(np.ptp(sim.muaps[i], axis=1).max()), 1) for i in sim.active_units],
            "sil": [round(u.sil, 3) for u in d.units_]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[101, 102])
    ap.add_argument("--snr", type=float, nargs="+", default=[20.0, 10.0])
    ap.add_argument("--param", action="append", default=[], help="NAME=VALUE for the Decomposer")
    a = ap.parse_args()
    params = {}
    for kv in a.param:
        k, v = kv.split("=")
        params[k] = json.loads(v) if v[0] in "0123456789-[{tfn" else v
    rows = []
    for seed in a.seeds:
        for snr in a.snr:
            r = run(seed, snr, params)
            rows.append(r)
            miss = [i for i, v in enumerate(r["best_roa_true"]) if v < 0.9]
            print(f"seed {seed} {snr:g} dB: {r['n_active']} active, {r['accepted']} accepted, sens {r['sensitivity']:.2f} "
                  f"prec {r['precision']:.2f}, {r['n_candidates']} candidates, {r['wall_s']} s", flush=True)
            for i in miss:
                o = r["oracle"][i]
                print(f"   missed unit {i}: best RoA {r['best_roa_true'][i]:.2f}, p2p {r['p2p_uv'][i]} uV, depth "
                      f"{r['depth_mm'][i]} mm; oracle SIL {o['sil']:.2f} RoA {o['roa']:.2f}", flush=True)
    print(json.dumps({"params": params, "rows": rows}))


if __name__ == "__main__":
    main()
