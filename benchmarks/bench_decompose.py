"""Speed, memory and accuracy of ``nmsctl decompose``, side by side with a PyPI peer.

Run ``python benchmarks/bench_decompose.py`` (``--quick`` skips the 120 s memory case and the
peer, ``--no-peer`` only the peer, ``--threads N`` sets the BLAS threads, default all). Every
case runs in a fresh subprocess, so its peak memory (max RSS, which includes Python, numpy and
the loaded or simulated data) is its own. Cases:

* ``real``: openhdemg's 64-channel OTBiolab+ test recording (2048 Hz, 32.5 s, GPL data read
  from the installed package, located without importing openhdemg), with the reference
  decomposition of 5 units: for each reference unit the best-matching nmsctl unit and its
  rate of agreement (±0.5 ms after the best constant lag within ±50 ms), plus the extra units.
* ``synthetic``: the simulator's 64 channels, 2048 Hz, 20 s, 29 active units, at 20 and 10 dB
  SNR (seeds 1 and 2): sensitivity (true units found with RoA >= 0.9) and precision (accepted
  units matching a true unit with RoA >= 0.9).
* ``synthetic_60s``: 64 channels x 60 s at 20 dB: wall time, CPU time, peak memory.
* ``long_120s``: 64 channels x 120 s: the 4 GB peak-memory requirement.
* ``peer_emgdecompy``: ``emgdecompy.decomposition.decomposition`` (defaults, M = 64) on the
  real recording, when installed (``pip install --no-deps --ignore-requires-python emgdecompy``
  plus scikit-learn; its plotting imports are stubbed here).

Wall times depend on what else runs on the machine: the 1-minute load average before each case
is printed with it. The last line is one JSON object with every figure.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _openhdemg_file():
    spec = importlib.util.find_spec("openhdemg")
    if spec is None or not spec.submodule_search_locations:
        return None
    p = Path(list(spec.submodule_search_locations)[0]) / "library" / "decomposed_test_files" / "otb_testfile.mat"
    return p if p.is_file() else None


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _score(truth, est, fs):
    from nmsctl.decomposition import match_units

    pairs, mat = match_units(truth, est, fs)
    sens = float(np.mean(mat.max(axis=1) >= 0.9)) if mat.size else 0.0
    prec = float(np.mean(mat.max(axis=0) >= 0.9)) if mat.size else 0.0
    return sens, prec, pairs, mat


def _fit(emg, fs, threads):
    from nmsctl.decomposition import Decomposer

    t0, c0 = time.perf_counter(), time.process_time()
    d = Decomposer(n_threads=threads).fit(emg, fs)
    return d, time.perf_counter() - t0, time.process_time() - c0


# ------------------------------------------------------------------------------------ cases

def case_real(threads):
    from nmsctl.io.emg import read_emg

    path = _openhdemg_file()
    if path is None:
        return {"skipped": "openhdemg not installed (pip install --no-deps openhdemg==0.1.2)"}
    t0 = time.perf_counter()
    rec = read_emg(path)
    t_read = time.perf_counter() - t0
    d, wall, cpu = _fit(rec.emg, rec.fs, threads)
    _, _, pairs, mat = _score(rec.reference, d.discharges_, rec.fs)
    matched = {j for j, _ in pairs}
    per_unit = [{"reference_unit": i, "n_reference": ag.n_a, "nmsctl_unit": j, "n_nmsctl": ag.n_b,
                 "roa": round(ag.roa, 4), "lag_samples": ag.lag} for i, (j, ag) in enumerate(pairs)]
    extra = [j for j in range(len(d.units_)) if j not in matched]
    return {
        "read_s": round(t_read, 2), "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "peak_rss_mb": round(_peak_rss_mb()),
        "blas_threads": d.n_threads_,
        "n_units": len(d.units_), "n_candidates": d.n_candidates_, "extension_factor": d.extension_factor_,
        "n_components": d.n_components_, "timings_s": {k: round(v, 2) for k, v in d.timings_.items()},
        "reference": per_unit, "all_reference_found_roa_ge_0.85": all(u["roa"] >= 0.85 for u in per_unit),
        "min_roa": min(u["roa"] for u in per_unit),
        "extra_units": len(extra), "extra_sil": [round(d.units_[j].sil, 3) for j in extra],
        "sil_all": sorted(round(u.sil, 3) for u in d.units_), "reference_matched_sil": [round(d.units_[j].sil, 3) for j, _ in pairs],
        "extra_pnr_db": [round(d.units_[j].pnr, 1) for j in extra],
        "extra_max_roa_to_reference": [round(float(mat[:, j].max()), 3) for j in extra],
    }


def case_synthetic(threads):
    from nmsctl.simulate import simulate_hdemg

    rows = []
    for seed in (1, 2):
        for snr in (20.0, 10.0):
            sim = simulate_hdemg(20.0, 2048.0, snr_db=snr, seed=seed)
            d, wall, cpu = _fit(sim.emg, sim.fs, threads)
            truth = [sim.discharges[i] for i in sim.active_units]
            sens, prec, _, mat = _score(truth, d.discharges_, sim.fs)
            rows.append({"seed": seed, "snr_db": snr, "active_units": len(truth), "accepted": len(d.units_),
                         "found_roa_ge_0.9": int(np.sum(mat.max(axis=1) >= 0.9)) if mat.size else 0,
                         "sensitivity": round(sens, 3), "precision": round(prec, 3),
                         "precision_roa_ge_0.5": round(float(np.mean(mat.max(axis=0) >= 0.5)) if mat.size else 0.0, 3),
                         "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "blas_threads": d.n_threads_})
    return {"rows": rows, "peak_rss_mb": round(_peak_rss_mb())}


def _long(duration, threads):
    from nmsctl.simulate import simulate_hdemg

    sim = simulate_hdemg(duration, 2048.0, snr_db=20.0, seed=3, ramp_s=5.0)
    emg, fs = sim.emg, sim.fs
    truth = [sim.discharges[i] for i in sim.active_units]
    del sim
    rss_data = _peak_rss_mb()
    d, wall, cpu = _fit(emg, fs, threads)
    sens, prec, _, _ = _score(truth, d.discharges_, fs)
    return {"duration_s": duration, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "peak_rss_mb": round(_peak_rss_mb()),
            "rss_before_fit_mb": round(rss_data), "n_units": len(d.units_), "active_units": len(truth),
            "sensitivity": round(sens, 3), "precision": round(prec, 3),
            "n_components": d.n_components_, "blas_threads": d.n_threads_,
            "timings_s": {k: round(v, 2) for k, v in d.timings_.items()}}


def case_synthetic_60s(threads):
    return _long(60.0, threads)


def case_long_120s(threads):
    out = _long(120.0, threads)
    out["within_4gb"] = out["peak_rss_mb"] < 4096
    return out


def case_peer_emgdecompy(threads):
    if importlib.util.find_spec("emgdecompy") is None:
        return {"skipped": "emgdecompy not installed"}
    import types

    class _Stub(types.ModuleType):
        """Any attribute is another stub; calling one returns a stub."""

        def __getattr__(self, name):
            if name.startswith("__"):
                raise AttributeError(name)
            return _Stub(f"{self.__name__}.{name}")

        def __call__(self, *args, **kwargs):
            return _Stub("result")

    # emgdecompy/__init__ imports its plotting module (altair, panel): stub them, we only decompose
    for name in ("altair", "panel", "panel.interact", "panel.widgets"):
        sys.modules.setdefault(name, _Stub(name))
    from emgdecompy.decomposition import decomposition

    from nmsctl.decomposition import match_units
    from nmsctl.io.emg import read_emg

    path = _openhdemg_file()
    if path is None:
        return {"skipped": "openhdemg not installed"}
    rec = read_emg(path)
    sig = np.empty((rec.n_channels,), dtype=object)
    for i in range(rec.n_channels):
        sig[i] = rec.emg[:, i].astype(np.float64)[None, :]
    t0, c0 = time.perf_counter(), time.process_time()
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        res = decomposition(sig, fs=rec.fs, random_seed=0)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    trains = [np.asarray(p, dtype=np.int64) for p in res["MUPulses"]]
    pairs, mat = match_units(rec.reference, trains, rec.fs)
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "peak_rss_mb": round(_peak_rss_mb()), "n_units": len(trains),
            "reference_roa": [round(ag.roa, 3) if ag else 0.0 for _, ag in pairs],
            "reference_matched_roa_ge_0.85": int(sum(1 for _, ag in pairs if ag and ag.roa >= 0.85)),
            "version": __import__("importlib.metadata").metadata.version("emgdecompy")}


CASES = {"real": case_real, "synthetic": case_synthetic, "synthetic_60s": case_synthetic_60s,
         "long_120s": case_long_120s, "peer_emgdecompy": case_peer_emgdecompy}


# ------------------------------------------------------------------------------------ driver

def _child(name, threads):
    threads = threads if threads == "auto" else int(threads)
    out = CASES[name](threads)
    print("RESULT " + json.dumps(out))


def _run_case(name, threads):
    load = os.getloadavg()[0]
    cmd = [sys.executable, str(Path(__file__).resolve()), "--case", name]
    if threads is not None:
        cmd += ["--threads", str(threads)]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    line = next((ln for ln in p.stdout.splitlines()[::-1] if ln.startswith("RESULT ")), None)
    if p.returncode != 0 or line is None:
        return {"error": (p.stderr or p.stdout).strip().splitlines()[-1:] or ["failed"], "load_1min_before": round(load, 2)}
    res = json.loads(line[len("RESULT "):])
    res["load_1min_before"] = round(load, 2)
    res["case_total_s"] = round(time.perf_counter() - t0, 1)
    return res


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CASES), help=argparse.SUPPRESS)
    ap.add_argument("--threads", default="auto", help="BLAS threads for nmsctl: a number or 'auto' (default: the cores not busy)")
    ap.add_argument("--quick", action="store_true", help="skip the 120 s case and the peer")
    ap.add_argument("--no-peer", action="store_true", help="skip the peer")
    args = ap.parse_args(argv)
    if args.case:
        _child(args.case, args.threads)
        return {}
    names = ["real", "synthetic", "synthetic_60s"]
    if not args.quick:
        names.append("long_120s")
        if not args.no_peer:
            names.append("peer_emgdecompy")
    figures = {"python": platform.python_version(), "cpus": os.cpu_count(), "threads": args.threads}
    for name in names:
        print(f"== {name} ...", flush=True)
        res = _run_case(name, args.threads)
        figures[name] = res
        _report(name, res)
    print(json.dumps(figures))
    return figures


def _report(name, r):
    if "skipped" in r or "error" in r:
        print(f"   {r.get('skipped') or r.get('error')}")
        return
    load = r.get("load_1min_before")
    if name == "real":
        print(f"   {r['wall_s']:.1f} s wall ({r['cpu_s']:.1f} s CPU, {r['blas_threads']} BLAS threads, load {load}), "
              f"peak {r['peak_rss_mb']} MB, {r['n_units']} units from {r['n_candidates']} candidates")
        for u in r["reference"]:
            print(f"   reference unit {u['reference_unit']} ({u['n_reference']} discharges) -> nmsctl unit "
                  f"{u['nmsctl_unit']} ({u['n_nmsctl']}): RoA {u['roa']:.3f} at lag {u['lag_samples']}")
        print(f"   extra units: {r['extra_units']} (SIL {r['extra_sil']})")
    elif name == "synthetic":
        print("   seed  SNR  active  accepted  found  sensitivity  precision  wall")
        for row in r["rows"]:
            print(f"   {row['seed']:4d} {row['snr_db']:4.0f}  {row['active_units']:6d}  {row['accepted']:8d}  "
                  f"{row['found_roa_ge_0.9']:5d}  {row['sensitivity']:11.2f}  {row['precision']:9.2f}  {row['wall_s']:5.1f} s")
    elif name in ("synthetic_60s", "long_120s"):
        print(f"   {r['duration_s']:.0f} s: {r['wall_s']:.1f} s wall ({r['cpu_s']:.1f} s CPU, load {load}), peak "
              f"{r['peak_rss_mb']} MB, {r['n_units']}/{r['active_units']} units, sensitivity {r['sensitivity']:.2f}, "
              f"precision {r['precision']:.2f}")
    elif name == "peer_emgdecompy":
        print(f"   emgdecompy {r['version']}: {r['wall_s']:.1f} s wall ({r['cpu_s']:.1f} s CPU, load {load}), "
              f"{r['n_units']} units, reference RoA {r['reference_roa']}")


if __name__ == "__main__":
    main()
