"""The seed chapter's example, simulated: HD-EMG of three ankle muscles during an isometric task.

Tibialis anterior (dorsiflexor), soleus and medial gastrocnemius (plantarflexors), one 64-channel
grid each (GR08MM1305), isometric at neutral ankle and 10 deg knee flexion: a dorsiflexion
contraction, then a plantarflexion contraction with slight tibialis co-activation. Soleus and
gastrocnemius share a common low-frequency (1-5 Hz) input on top of their excitation profile
(synergists; Laine et al. 2015), tibialis anterior has its own: the coherence between soleus
and gastrocnemius CSTs is planted in the delta band and absent between them and tibialis
anterior.

Ground truth written next to the EMG: the discharges (``<muscle>_truth.csv``), each pool's
force from every unit's twitch (Fuglevand et al. 1993; :mod:`nmsctl.simulate.force`), stored
as the aux ``force`` channel of each file (what a dynamometer of that muscle alone would show)
and, normalised per muscle, as ``truth_activation.sto`` (the activation a model driven by every
unit's true twitch would use); ``isometric_ik.mot`` holds the joint angles.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from nmsctl.simulate.force import pool_force, pool_twitches
from nmsctl.simulate.hdemg import simulate_hdemg, write_simulation
from nmsctl.simulate.pools import band_noise

__all__ = ["ANKLE_MUSCLES", "ankle_excitations", "simulate_ankle"]

#: grid name -> (muscle name in the files, model MTU)
ANKLE_MUSCLES = {"ta": ("tibialis_anterior", "tib_ant_r"), "sol": ("soleus", "soleus_r"),
                 "gm": ("medial_gastrocnemius", "med_gas_r")}


def ankle_excitations(duration_s: float, fs: float, rng, *, common_rms: float = 0.03):
    """Excitation profiles in [0, 1] per grid name (see the module docstring)."""
    n = int(round(duration_s * fs))
    t = np.arange(n) / fs
    d = duration_s

    def trap(t0, t1, t2, t3, level):
        return np.interp(t, [0, t0, t1, t2, t3, d], [0, 0, level, level, 0, 0])

    ta = trap(0.05 * d, 0.15 * d, 0.38 * d, 0.46 * d, 0.30) + trap(0.55 * d, 0.65 * d, 0.85 * d, 0.93 * d, 0.06)
    pf = trap(0.52 * d, 0.65 * d, 0.85 * d, 0.93 * d, 1.0)
    common = band_noise(n, fs, (1.0, 5.0), rng, rms=common_rms)
    own = band_noise(n, fs, (1.0, 5.0), rng, rms=common_rms)
    on = lambda e: np.where(e > 0, 1.0, 0.0)  # noqa: E731  the fluctuation rides on the contraction
    return {"ta": np.clip(ta + own * on(ta), 0, 1),
            "sol": np.clip(0.30 * pf + common * on(pf), 0, 1),
            "gm": np.clip(0.25 * pf + common * on(pf), 0, 1)}


def simulate_ankle(out_dir, *, duration_s: float = 12.0, fs: float = 2048.0, n_units: int = 40,
                   snr_db: float = 20.0, seed: int = 0, provenance=None) -> list:
    """Write the three grids, the truth and the joint angles into ``out_dir``; returns the files."""
    from nmsctl.io.atomic import atomic_write
    from nmsctl.io.sto import write_sto

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    exc = ankle_excitations(duration_s, fs, rng)
    files, truth_act, names, info = [], [], [], {}
    P, T = pool_twitches(n_units)
    for k, (grid, (muscle, mtu)) in enumerate(ANKLE_MUSCLES.items()):
        sim = simulate_hdemg(duration_s, fs, n_units=n_units, excitation=exc[grid], snr_db=snr_db,
                             seed=seed * 10 + k + 1)
        force = pool_force(sim.discharge_times, fs, sim.n_samples, P, T)
        files += write_simulation(sim, out / f"{grid}.h5", muscle=muscle, provenance=provenance,
                                  aux={"force": force})
        truth_act.append(force / force.max())
        names.append(muscle)
        info[grid] = {"muscle": muscle, "mtu": mtu, "active_units": len(sim.active_units), "seed": sim.seed,
                      "max_force_twitch_units": float(force.max())}
    t = np.arange(int(round(duration_s * fs))) / fs
    files.append(write_sto(out / "truth_activation.sto", t, np.array(truth_act).T, names, name="truth_activation",
                           provenance=provenance,
                           comments="true activation per muscle: sum of every unit's true twitch / its maximum"))
    tk = np.arange(0.0, duration_s + 1e-9, 0.01)
    ang = np.column_stack([np.zeros_like(tk), np.full_like(tk, -10.0), np.zeros_like(tk)])
    files.append(write_sto(out / "isometric_ik.mot", tk, ang, ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"],
                           name="Coordinates", in_degrees=True, provenance=provenance,
                           comments="isometric: knee 10 deg flexion, ankle neutral"))
    with atomic_write(out / "truth.json") as fh:
        json.dump({"duration_s": duration_s, "fs": fs, "n_units": n_units, "snr_db": snr_db, "seed": seed,
                   "twitches": "Fuglevand et al. 1993 (RP 100, RT 3, TL 90 ms)", "grids": info,
                   "common_input": "soleus and medial_gastrocnemius share a 1-5 Hz input; tibialis_anterior has its own"},
                  fh, indent=2)
    files.append(out / "truth.json")
    return files
