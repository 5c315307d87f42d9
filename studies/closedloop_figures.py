"""Figures of a closed-loop run from its results directory: R² per DOF closed vs open loop, how
far adjusted excitations moved from the recorded ones, peaks of synthesised excitations.

    nmsctl run setups/ceinms_testdata_hybrid.xml -o /tmp/hybrid
    python studies/closedloop_figures.py /tmp/hybrid
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np


def main(results_dir):
    results_dir = Path(results_dir)
    summary = json.loads((results_dir / "metrics.json").read_text())
    with h5py.File(results_dir / "results.h5") as h5:
        for trial, info in summary["trials"].items():
            g = h5[trial]
            names = list(g.attrs["mtu_names"])
            role = g["closed_loop_role"][:]
            adj = g["excitation_adjustment"][:]
            ex = g["closed_loop_excitation"][:]
            r2 = "  ".join(f"{d} {m['open_loop_r2']:.2f}->{m['r2']:.2f}" for d, m in info["dofs"].items())
            tracked = role == 1
            moved = np.sqrt(np.mean(adj[:, tracked] ** 2)) if tracked.any() else float("nan")
            synth = ", ".join(f"{names[j]} peak {ex[:, j].max():.2f} mean {ex[:, j].mean():.2f}"
                              for j in np.flatnonzero(role == 2))
            print(f"{trial}: R2 open->closed {r2}")
            print(f"  adjusted MTUs: {int(tracked.sum())}, RMS adjustment {moved:.3f} "
                  f"(max |adj| {np.abs(adj[:, tracked]).max() if tracked.any() else float('nan'):.2f}); "
                  f"synthesised: {synth}")


if __name__ == "__main__":
    main(sys.argv[1])
