"""Time ``evaluate_bspline`` on the hot-path case: 22 MTUs x 2 DOFs, 10,000 poses.

Run ``python benchmarks/bench_kinematics.py``. For length only, length + moment arms, and all
outputs it prints microseconds per pose with all numba threads (the default path for a trial)
and with one thread, as the best and the median of repeated calls (the median shows how much
a shared machine disturbs the threaded path). The last line is one JSON object of the figures.
"""
from __future__ import annotations

import json
import os
import platform
import time

import numba
import numpy as np

from nmsctl.kinematics import SplineGrid, evaluate_bspline

N_MTUS = 22
N_POSES = 10_000
N_NODES = 9
REPEATS = 60


def timings(func, repeats: int) -> np.ndarray:
    """Wall times of ``repeats`` calls, in seconds."""
    out = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        func()
        out[i] = time.perf_counter() - t0
    return out


def main() -> dict:
    rng = np.random.default_rng(7)
    grid = SplineGrid(
        ("knee_angle_r", "ankle_angle_r"),
        np.deg2rad([-120.0, -40.0]),
        np.deg2rad([0.0, 30.0]),
        [N_NODES, N_NODES],
    )
    coef = rng.normal(0.3, 0.05, size=(N_MTUS, *grid.shape))
    angles = np.column_stack([rng.uniform(lo, hi, N_POSES) for lo, hi in zip(grid.lower, grid.upper)])

    t0 = time.perf_counter()
    evaluate_bspline(grid, coef, angles)  # warm-up: JIT compile (or load the cache), start threads
    warmup = time.perf_counter() - t0

    max_threads = numba.get_num_threads()
    figures = {
        "n_mtus": N_MTUS,
        "n_dofs": grid.n_dofs,
        "n_nodes": N_NODES,
        "n_poses": N_POSES,
        "threads": max_threads,
        "cpus": os.cpu_count(),
        "threading_layer": numba.threading_layer(),
        "warmup_s": round(warmup, 3),
    }
    for threads in sorted({max_threads, 1}, reverse=True):
        numba.set_num_threads(threads)
        for label, deriv in (("length", 0), ("length_moment_arms", 1), ("all", 2)):
            t = timings(lambda: evaluate_bspline(grid, coef, angles, derivatives=deriv), REPEATS)
            best, median = (np.array([t.min(), np.median(t)]) / N_POSES * 1e6).round(4)
            key = f"us_per_pose_{label}_{threads}thr"
            figures[key] = float(best)
            figures[key + "_median"] = float(median)
            print(f"{threads} thread(s) {label:>20s}: best {best:7.4f}  median {median:7.4f} us/pose")
    numba.set_num_threads(max_threads)
    figures["machine"] = platform.processor() or platform.machine()
    return figures


if __name__ == "__main__":
    print(json.dumps(main()))
