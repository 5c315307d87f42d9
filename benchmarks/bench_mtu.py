"""Time the elastic-tendon MTU forward solve: 10 MTUs x 100,000 frames.

Run ``python benchmarks/bench_mtu.py``. After a JIT warm-up (compile or load the numba cache,
start the threads) it times, as best and median of repeated calls:

- ``solve_elastic`` with the defaults (offline velocity passes, up to 3), the headline figure;
- ``solve_elastic(max_passes=1)`` (one equilibrium pass plus the output evaluation), with all
  threads and with one (the one-thread figure shows how much a shared machine disturbs the
  threaded ones);
- ``solve_stiff`` for reference.

It prints ns per muscle-frame, muscle-frames per second, the peak resident memory of the process
(``resource.getrusage(...).ru_maxrss``) and a comparison with OpenSim's Millard2012 equilibrium,
about 10 us per muscle-frame as quoted in ``../shared/data/README.md`` (measured there with
OpenSim 4.6 on this kind of machine, not here). The last line is one JSON object of the figures.

Inputs are synthetic but realistic: the parameters of 10 lower-limb muscles of OpenSim's scaled
Rajagopal 2016 model (``opensim-reference/params.csv``), 100 Hz frames (1000 s of gait-like
cycles at ~1 Hz), bursty activations between 0.02 and 0.85 and MTU lengths swinging by
±20 % of the optimal fibre length around a taut tendon.
"""
from __future__ import annotations

import json
import os
import platform
import resource
import time

import numba
import numpy as np

from nmsctl.mtu.curves import CurveSet
from nmsctl.mtu.dynamics import MTUParameters, solve_elastic, solve_stiff

N_FRAMES = 100_000
RATE = 100.0  # Hz
REPEATS = 7
MILLARD_US = 10.0  # OpenSim Millard2012 computeEquilibrium per muscle-frame (quoted, not measured)

# name, Fmax [N], l0 [m], lts [m], phi0 [rad], vmax [l0/s]  (opensim-reference/params.csv)
MUSCLES = [
    ("soleus_r", 6194.842623, 0.05243536532, 0.3352884098, 0.38142888, 10),
    ("gasmed_r", 3115.514754, 0.07004822176, 0.4594688444, 0.16568155, 10),
    ("gaslat_r", 1575.059016, 0.08102791344, 0.4391947772, 0.21022682, 10),
    ("tibant_r", 1227.452459, 0.0807343155, 0.2842380142, 0.19518281, 10),
    ("perlong_r", 1115.371421, 0.06056614383, 0.3960891829, 0.24795247, 10),
    ("perbrev_r", 521.2015988, 0.05426063529, 0.176320214, 0.20523612, 10),
    ("recfem_r", 2191.740984, 0.07635157223, 0.4530827556, 0.2170149, 10),
    ("vaslat_r", 5148.767213, 0.1186528532, 0.2241220561, 0.25286729, 10),
    ("bflh_r", 1313.183607, 0.09598149532, 0.3269844632, 0.17591823, 10),
    ("semimem_r", 2200.986885, 0.08413311366, 0.3277278265, 0.25456146, 10),
]


def make_inputs(rng):
    """Parameters, time, activation (n, m) and MTU length (n, m)."""
    names, fmax, l0, lts, phi0, vmax = (np.array(c) for c in zip(*MUSCLES))
    params = MTUParameters.from_arrays(
        names=list(names), max_isometric_force=fmax.astype(float), optimal_fibre_length=l0.astype(float),
        tendon_slack_length=lts.astype(float), pennation_at_optimal=phi0.astype(float),
        max_contraction_velocity=vmax.astype(float), damping=0.1, percentage_change=0.15)
    m = params.n_mtus
    t = np.arange(N_FRAMES) / RATE
    cycle = 2 * np.pi * rng.uniform(0.9, 1.1, m) * t[:, None] + rng.uniform(0, 2 * np.pi, m)
    burst = np.maximum(0.0, np.sin(cycle)) ** 2 + 0.3 * np.maximum(0.0, np.sin(2 * cycle + 1.0)) ** 3
    act = np.clip(0.02 + 0.8 * burst / burst.max(axis=0), 0.0, 1.0)
    stretch = 1.0 + 0.2 * np.sin(cycle - 0.8) + 0.05 * np.sin(3 * cycle)
    lmt = params.tendon_slack_length * 1.02 + params.optimal_fibre_length * np.cos(
        params.pennation_at_optimal) * stretch
    return params, t, act, lmt


def timings(func, repeats: int):
    """Wall times of ``repeats`` calls [s], and the last result."""
    out = np.empty(repeats)
    result = None
    for i in range(repeats):
        result = None  # free the previous result first, so peak memory is one solve's
        t0 = time.perf_counter()
        result = func()
        out[i] = time.perf_counter() - t0
    return out, result


def main() -> dict:
    rng = np.random.default_rng(11)
    params, t, act, lmt = make_inputs(rng)
    curves = CurveSet.ceinms_default()
    m = params.n_mtus
    muscle_frames = m * N_FRAMES

    t0 = time.perf_counter()
    small = slice(0, 200)
    solve_elastic(t[small], act[small], lmt[small], params, curves)  # JIT warm-up
    solve_stiff(t[small], act[small], lmt[small], params, curves)
    warmup = time.perf_counter() - t0

    figures = {
        "n_mtus": m,
        "n_frames": N_FRAMES,
        "rate_hz": RATE,
        "threads": numba.get_num_threads(),
        "cpus": os.cpu_count(),
        "threading_layer": numba.threading_layer(),
        "warmup_s": round(warmup, 3),
    }
    threads = numba.get_num_threads()
    cases = [
        ("elastic", threads, lambda: solve_elastic(t, act, lmt, params, curves)),
        ("elastic_1pass", threads, lambda: solve_elastic(t, act, lmt, params, curves, max_passes=1)),
        ("elastic_1pass_1thread", 1, lambda: solve_elastic(t, act, lmt, params, curves, max_passes=1)),
        ("stiff", threads, lambda: solve_stiff(t, act, lmt, params, curves)),
    ]
    for label, n_threads, func in cases:
        numba.set_num_threads(n_threads)
        wall, state = timings(func, REPEATS)
        best, median = wall.min(), float(np.median(wall))
        ns = best / muscle_frames * 1e9
        figures[f"{label}_s_best"] = round(best, 4)
        figures[f"{label}_s_median"] = round(median, 4)
        figures[f"{label}_ns_per_muscle_frame"] = round(ns, 1)
        figures[f"{label}_muscle_frames_per_s"] = round(muscle_frames / best)
        extra = ""
        if label.startswith("elastic"):
            figures[f"{label}_passes"] = state.n_passes
            figures[f"{label}_failed"] = state.n_failed
            figures[f"{label}_max_rel_residual"] = float(
                np.max(np.abs(state.residual[state.converged]) / np.broadcast_to(
                    params.effective_max_force, state.residual.shape)[state.converged]))
            extra = f"  passes {state.n_passes}, failed {state.n_failed}"
        print(f"{label:>21s}: best {best * 1e3:8.1f} ms  median {median * 1e3:8.1f} ms  "
              f"{ns:7.1f} ns/muscle-frame  {muscle_frames / best / 1e6:6.2f} M muscle-frames/s{extra}")

    numba.set_num_threads(threads)
    # ru_maxrss is in kilobytes on Linux.
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    figures["peak_rss_mb"] = round(peak_mb, 1)
    speedup = MILLARD_US * 1e3 / figures["elastic_ns_per_muscle_frame"]
    figures["millard_us_per_muscle_frame_quoted"] = MILLARD_US
    figures["speedup_vs_millard_quoted"] = round(speedup, 1)
    print(f"peak RSS {peak_mb:.0f} MB")
    print(f"OpenSim Millard2012 equilibrium: ~{MILLARD_US:.0f} us per muscle-frame (quoted from "
          f"../shared/data/README.md, not measured here) -> elastic solve here is ~{speedup:.0f}x faster")
    figures["machine"] = platform.processor() or platform.machine()
    return figures


if __name__ == "__main__":
    print(json.dumps(main()))
