"""MUAPs of a second, independent simulator: MyoGen's multi-layer cylindrical volume conductor
(Farina et al. 2004), for validation only (never tuning).

MyoGen (PyPI ``myogen``, AGPL/GPL-compatible research code by others) needs Python >= 3.12 and
NEURON; it runs in its own virtual environment, not nmsctl's:

    python3.12 -m venv .venv312 && .venv312/bin/pip install myogen==0.12.0
    .venv312/bin/python studies/myogen_muaps.py --seed 1 --units 20 -o /tmp/myogen_s1.npz

Writes the MUAPs (units x 64 channels x samples, 8 x 8 grid, 10 mm, 2048 Hz, monopolar),
the recruitment thresholds and the parameters to an .npz; ``studies/_common.py``
(``myogen_recording``) turns them into recordings with a motor-neuron pool and noise.
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--units", type=int, default=20)
    ap.add_argument("--radius", type=float, default=12.0, help="muscle radius, mm")
    ap.add_argument("--fat", type=float, default=1.0, help="fat thickness, mm")
    ap.add_argument("--tz", type=int, default=256, help="t/z discretisation of the volume conductor")
    ap.add_argument("--density", type=float, default=5.0, help="fibres per mm^2 (MyoGen simulates every fibre)")
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args()
    import myogen
    import quantities as pq
    from myogen import simulator

    myogen.set_random_seed(a.seed) if hasattr(myogen, "set_random_seed") else None
    t0 = time.perf_counter()
    rt = simulator.RecruitmentThresholds(N=a.units, recruitment_range__ratio=30, mode="fuglevand")
    thr = rt[0] if isinstance(rt, tuple) else getattr(rt, "rt", rt)
    muscle = simulator.Muscle(recruitment_thresholds=np.asarray(thr), radius__mm=a.radius * pq.mm,
                              length__mm=80.0 * pq.mm, mean_fiber_length__mm=80.0 * pq.mm,
                              var_fiber_length__mm=4.0 * pq.mm, fat_thickness__mm=a.fat * pq.mm,
                              fiber_density__fibers_per_mm2=a.density * pq.mm ** -2, autorun=True)
    grid = simulator.SurfaceElectrodeArray(num_rows=8, num_cols=8, inter_electrode_distance__mm=10 * pq.mm,
                                           electrode_radius__mm=2.5 * pq.mm)
    emg = simulator.SurfaceEMG(muscle_model=muscle, electrode_arrays=[grid], sampling_frequency__Hz=2048.0 * pq.Hz,
                               sampling_points_in_t_and_z_domains=a.tz)
    block = emg.simulate_muaps(n_jobs=1, verbose=True, use_gpu=False)
    from scipy.signal import resample_poly

    muaps = []
    for seg in block.groups[0].segments:
        sig = seg.analogsignals[0]
        arr = np.asarray(sig.magnitude, dtype=np.float64)  # (time, 8, 8) or (time, 64)
        arr = arr.reshape(arr.shape[0], -1).T  # channels x time
        fs_m = float(sig.sampling_rate.rescale("Hz").magnitude)
        up, down = 2048, int(round(fs_m))
        g = np.gcd(up, down)
        muaps.append(resample_poly(arr, up // g, down // g, axis=1))
    n_t = min(m.shape[1] for m in muaps)
    muaps = np.stack([m[:, :n_t] for m in muaps]) * 1000.0  # mV -> uV
    # centre the window on the discharge so that nmsctl's recording builder (onset = middle) keeps all of it
    muaps = np.concatenate([np.zeros_like(muaps), muaps], axis=2)
    np.savez(a.output, muaps=muaps.astype(np.float32), thresholds=np.asarray(thr, dtype=np.float64),
             params=np.array([a.seed, a.units, a.radius, a.fat, a.tz, a.density]))
    print(f"{muaps.shape} MUAPs in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
