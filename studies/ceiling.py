"""What raises the ceiling? The CKC oracle (studies/_common.oracle) under other extension
factors and whitening ranks, on our simulator (tuning conditions only).

    nice python studies/ceiling.py --conditions 2,3 --R 8 12 16 24 --scale 0.5 1 2

``scale`` multiplies the "auto" whitening threshold (the mean of the smaller half of the
eigenvalues): above 1 fewer components are kept (less noise in every spike-triggered
estimate), below 1 more. Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import cached, oracle  # noqa: E402
from search_variants import CONDITIONS, condition  # noqa: E402


def whitened_scaled(emg, fs, R, scale):
    from nmsctl.decomposition.preprocessing import bandpass
    from nmsctl.decomposition.whitening import extended_covariance, whiten, whitening_matrix

    x = np.ascontiguousarray(np.asarray(emg, dtype=np.float64).T)
    x -= x.mean(axis=1, keepdims=True)
    x = bandpass(x, fs, 20.0, 500.0)
    C = extended_covariance(x, R)
    lam = np.linalg.eigvalsh(C)[::-1]
    thr = scale * float(np.mean(lam[len(lam) // 2:]))
    P, _, _ = whitening_matrix(C, thr)
    return whiten(x, P, R)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--conditions", default="2,3")
    ap.add_argument("--R", type=int, nargs="+", default=[16])
    ap.add_argument("--scale", type=float, nargs="+", default=[1.0])
    a = ap.parse_args()
    out = []
    for ci in map(int, a.conditions.split(",")):
        c = CONDITIONS[ci]
        sim, truth, _ = condition(*c)
        for R in a.R:
            for sc in a.scale:
                def run(sim=sim, truth=truth, R=R, sc=sc):
                    t0 = time.perf_counter()
                    Z = whitened_scaled(sim.emg, sim.fs, R, sc)
                    o = oracle(Z, truth, sim.fs)
                    return {"K": int(Z.shape[0]), "roa": [x["roa"] for x in o], "sil": [x["sil"] for x in o],
                            "s": round(time.perf_counter() - t0, 1)}
                r = cached(f"ceiling_c{ci}_R{R}_s{sc:g}", run)
                ok = (np.array(r["roa"]) >= 0.9) & (np.array(r["sil"]) >= 0.9)
                out.append({"condition": c, "R": R, "scale": sc, "K": r["K"], "findable": int(ok.sum()),
                            "n": len(ok), "mean_roa": round(float(np.mean(r["roa"])), 3)})
                print(f"{c} R={R:2d} scale={sc:g}: K={r['K']}, findable {ok.sum()}/{len(ok)}, mean RoA "
                      f"{np.mean(r['roa']):.3f} ({r['s']} s)", flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
