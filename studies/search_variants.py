"""Which search settings find the units a linear filter can find? (tuning: our simulator only).

    nice python studies/search_variants.py --variant base --variant patience=6 ...

Conditions: our simulator (8x8 grid, 2048 Hz, band-limited noise, trapezoid), several seeds,
pool sizes and SNRs. For each, the upper bound (muniverse-style oracle from the true MUAPs)
counts the units a linear filter separates (oracle RoA >= 0.9); a variant's *search
efficiency* is the share of those it finds. Cached per condition and variant. Last line JSON.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import cached, oracle, own_simulation, score, whitened  # noqa: E402

CONDITIONS = [  # (seed, n_units, level, snr)
    (201, 20, 1.0, 20.0), (202, 20, 1.0, 10.0), (203, 30, 0.5, 20.0), (204, 30, 0.5, 10.0),
    (205, 40, 0.4, 15.0), (206, 20, 1.0, 30.0),
]


def _parse(variant):
    if variant == "base":
        return {}
    out = {}
    for kv in variant.split(","):
        k, v = kv.split("=")
        out[k] = json.loads(v) if v[0] in "0123456789-[{tfn" else v
    return out


def condition(seed, n_units, level, snr):
    sim = own_simulation(seed, snr, n_units=n_units, level=level)
    act = sim.active_units
    return sim, [sim.discharges[i] for i in act], sim.muaps[act]


def run_oracle(c):
    sim, truth, muaps = condition(*c)
    Z, R, _ = whitened(sim.emg, sim.fs)
    o = oracle(Z, truth, sim.fs)
    return {"oracle_roa": [x["roa"] for x in o], "oracle_sil": [x["sil"] for x in o], "K": int(Z.shape[0])}


def run_variant(c, params):
    from nmsctl.decomposition import Decomposer

    sim, truth, _ = condition(*c)
    t0 = time.perf_counter()
    d = Decomposer(n_threads=1, **params).fit(sim.emg, sim.fs)
    wall = time.perf_counter() - t0
    sc = score(truth, d.discharges_, sim.fs)
    return {"wall_s": round(wall, 2), "accepted": len(d.units_), "n_candidates": d.n_candidates_, **sc,
            "sil": [round(u.sil, 3) for u in d.units_], "pnr": [round(u.pnr, 2) for u in d.units_],
            "cov_isi": [round(u.cov_isi, 3) for u in d.units_], "n_discharges": [len(u.discharges) for u in d.units_],
            "timings": {k: round(v, 2) for k, v in d.timings_.items()}}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--variant", action="append", default=[])
    ap.add_argument("--tag", default="v0", help="code version tag for the cache key")
    ap.add_argument("--conditions", default="all")
    a = ap.parse_args()
    conds = CONDITIONS if a.conditions == "all" else [CONDITIONS[int(i)] for i in a.conditions.split(",")]
    out = {}
    for v in a.variant or ["base"]:
        params = _parse(v)
        rows = []
        for c in conds:
            key = "c" + "_".join(str(x) for x in c)
            orc = cached(f"ckc_oracle_{key}", lambda: run_oracle(c))
            r = cached(f"var_{a.tag}_{key}_{v}", lambda: run_variant(c, params))
            ok = (np.array(orc["oracle_roa"]) >= 0.9) & (np.array(orc["oracle_sil"]) >= 0.9)
            got = np.array(r["best_roa_true"]) >= 0.9
            rows.append({"condition": c, "n_active": len(ok), "oracle_findable": int(ok.sum()), "found": int(got.sum()),
                         "found_of_findable": int((ok & got).sum()), "accepted": r["accepted"],
                         "precision": r["precision"], "wall_s": r["wall_s"], "n_candidates": r["n_candidates"]})
            x = rows[-1]
            print(f"{v:30s} {str(c):26s} active {x['n_active']:2d} oracle {x['oracle_findable']:2d} found "
                  f"{x['found']:2d} ({x['found_of_findable']:2d} of findable) acc {x['accepted']:2d} prec "
                  f"{x['precision']:.2f} cand {x['n_candidates']:3d} {x['wall_s']:5.1f} s", flush=True)
        out[v] = rows
        tot = {k: sum(r[k] for r in rows) for k in ("n_active", "oracle_findable", "found", "found_of_findable", "accepted")}
        print(f"== {v}: {tot}, wall {sum(r['wall_s'] for r in rows):.0f} s", flush=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
