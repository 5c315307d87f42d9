"""R² of the ankle example's moment and stiffness against the simulated truth.

    python studies/compare_ankle_example.py [results/ankle_example]

Reads run_truth, run_mu_twitch and run_cst (results.h5 of `nmsctl run setups/ankle_*.xml`) and
prints, per model, R² and RMSE of the ankle moment and joint stiffness against run_truth (the
same musculoskeletal model driven by every simulated unit's true twitch), then one JSON line.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np


def load(run: Path, trial: str = "ankle_isometric"):
    with h5py.File(run / "results.h5", "r") as f:
        g = f[trial]
        return {k: g[k][()] for k in ("time", "joint_moments", "joint_stiffness", "activation")}


def r2(y, yh):
    y, yh = np.ravel(y), np.ravel(yh)
    return float(1 - np.sum((y - yh) ** 2) / np.sum((y - y.mean()) ** 2)), float(np.sqrt(np.mean((y - yh) ** 2)))


def compare(root) -> dict:
    root = Path(root)
    truth = load(root / "run_truth")
    out = {}
    for name in ("mu_twitch", "cst"):
        r = load(root / f"run_{name}")
        assert np.array_equal(r["time"], truth["time"])
        out[name] = {"moment_r2": r2(truth["joint_moments"], r["joint_moments"])[0],
                     "moment_rmse_nm": r2(truth["joint_moments"], r["joint_moments"])[1],
                     "stiffness_r2": r2(truth["joint_stiffness"], r["joint_stiffness"])[0],
                     "stiffness_rmse_nm_per_rad": r2(truth["joint_stiffness"], r["joint_stiffness"])[1],
                     "activation_r2": [r2(truth["activation"][:, j], r["activation"][:, j])[0]
                                       for j in range(truth["activation"].shape[1])
                                       if np.ptp(truth["activation"][:, j]) > 0]}
    out["truth_moment_range_nm"] = [float(truth["joint_moments"].min()), float(truth["joint_moments"].max())]
    out["truth_stiffness_range_nm_per_rad"] = [float(truth["joint_stiffness"].min()), float(truth["joint_stiffness"].max())]
    return out


if __name__ == "__main__":
    res = compare(sys.argv[1] if len(sys.argv) > 1 else "results/ankle_example")
    for k in ("mu_twitch", "cst"):
        v = res[k]
        print(f"{k:10s} moment R2 {v['moment_r2']:.3f} (RMSE {v['moment_rmse_nm']:.2f} N m), "
              f"stiffness R2 {v['stiffness_r2']:.3f} (RMSE {v['stiffness_rmse_nm_per_rad']:.1f} N m/rad)")
    print(json.dumps(res))
