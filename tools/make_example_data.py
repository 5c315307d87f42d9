"""Generate ``example_data/``: a synthetic, deterministic walking-like trial with ground truth.

The trial is made by nmsctl's own forward model with the embedded default model's parameters
(``models/lower_limb_knee_ankle_r.xml``), an elastic tendon, and *independent* geometry: MTU
lengths and moment arms come from a cubic interpolant of OpenSim's own sampled path lengths
(``../shared/data/opensim-reference/mtu_grid_gait2392.csv``), not from the model's B-splines.
Gaussian noise (seeded, 0.5 N*m) is added to the moments. Running ``nmsctl run
setups/example_walk.xml`` must therefore reproduce these moments to R^2 > 0.99 only if the
B-spline kinematics, the excitation mapping and the MTU dynamics are all right.

Run from the repository root:  python tools/make_example_data.py [OUT_DIR]
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.interpolate import CubicSpline, RegularGridInterpolator

from nmsctl.io.sto import write_sto
from nmsctl.pipeline import TrialInputs, simulate
from nmsctl.setup.model_xml import read_model

REPO = Path(__file__).resolve().parents[1]
GRID_CSV = REPO.parent / "shared" / "data" / "opensim-reference" / "mtu_grid_gait2392.csv"
OUT = REPO / "example_data"
SEED = 2026
DURATION_S, FS_KIN, FS_EMG, CYCLE_S = 6.0, 100.0, 1000.0, 1.1
MOMENT_NOISE_NM = 0.5

# (phase, value) key points over one gait cycle, degrees (knee: flexion; ankle: dorsiflexion +)
KNEE_FLEXION = [(0.0, 4), (0.15, 18), (0.40, 5), (0.60, 38), (0.72, 60), (0.88, 25), (1.0, 4)]
ANKLE = [(0.0, 0), (0.08, -6), (0.45, 10), (0.62, -16), (0.75, -2), (0.9, 1), (1.0, 0)]
# channel -> list of (phase centre, width, amplitude) Gaussian bursts (typical gait EMG timing)
BURSTS = {
    "tib_ant_r": [(0.03, 0.06, 0.45), (0.72, 0.10, 0.30)],
    "per_long_r": [(0.35, 0.12, 0.30)],
    "per_brev_r": [(0.38, 0.12, 0.25)],
    "soleus_r": [(0.40, 0.12, 0.55)],
    "med_gas_r": [(0.45, 0.10, 0.60)],
    "lat_gas_r": [(0.45, 0.10, 0.45)],
    "rect_fem_r": [(0.08, 0.06, 0.25), (0.58, 0.06, 0.20)],
    "vas_med_r": [(0.10, 0.07, 0.50)],
    "vas_lat_r": [(0.10, 0.07, 0.55)],
    "semimem_r": [(0.92, 0.08, 0.40), (0.05, 0.06, 0.30)],
    "bifemlh_r": [(0.90, 0.08, 0.45), (0.04, 0.06, 0.25)],
}
MAPPING = {  # MTU -> channels (as written in setups/example_walk.xml)
    "per_tert_r": [("per_long_r", 1.0)],
    "vas_int_r": [("vas_lat_r", 0.5), ("vas_med_r", 0.5)],
    "semiten_r": [("semimem_r", 1.0)],
    "bifemsh_r": [("bifemlh_r", 1.0)],
}


def periodic_profile(keys, t):
    phase, value = np.array(keys, dtype=float).T
    spline = CubicSpline(phase * CYCLE_S, value, bc_type="periodic")
    return spline(np.mod(t, CYCLE_S))


def bursts(t, spec, rng):
    phase = np.mod(t, CYCLE_S) / CYCLE_S
    x = np.full_like(t, 0.02)
    for centre, width, amp in spec:
        d = np.minimum(np.abs(phase - centre), 1 - np.abs(phase - centre))  # periodic distance
        x += amp * np.exp(-0.5 * (d / width) ** 2)
    # slow cycle-to-cycle amplitude variation, as in real envelopes
    cycles = np.floor(t / CYCLE_S).astype(int)
    gain = 1 + 0.15 * rng.standard_normal(cycles.max() + 1)
    return np.clip(x * gain[cycles], 0, 1)


def geometry(muscles, knee_rad, ankle_rad):
    """Lengths and moment arms (-dL/dq) from a cubic interpolant of OpenSim's sampled paths."""
    df = pd.read_csv(GRID_CSV)
    kq = np.radians(np.sort(df["knee_angle_r_deg"].unique()))
    aq = np.radians(np.sort(df["ankle_angle_r_deg"].unique()))
    pts = np.column_stack([knee_rad, ankle_rad])
    h = 1e-5
    L = np.empty((len(knee_rad), len(muscles)))
    R = np.empty((len(knee_rad), len(muscles), 2))
    for j, m in enumerate(muscles):
        sub = df[df["muscle"] == m].sort_values(["knee_angle_r_deg", "ankle_angle_r_deg"])
        grid = sub["mtu_length_m"].to_numpy().reshape(len(kq), len(aq))
        f = RegularGridInterpolator((kq, aq), grid, method="cubic")
        L[:, j] = f(pts)
        for k in range(2):
            step = np.zeros(2)
            step[k] = h
            R[:, j, k] = -(f(pts + step) - f(pts - step)) / (2 * h)
    return L, R


def main(out=None) -> None:
    out_dir = Path(out) if out is not None else OUT
    rng = np.random.default_rng(SEED)
    model = read_model(REPO / "models" / "lower_limb_knee_ankle_r.xml")
    t_kin = np.round(np.arange(0, DURATION_S + 1e-9, 1 / FS_KIN), 6)
    t_emg = np.round(np.arange(0, DURATION_S + 1e-9, 1 / FS_EMG), 6)
    knee_flex = periodic_profile(KNEE_FLEXION, t_kin)
    ankle = periodic_profile(ANKLE, t_kin)
    knee_rad, ankle_rad = np.radians(-knee_flex), np.radians(ankle)  # OpenSim: knee_angle_r = -flexion
    channels = list(BURSTS)
    envelopes = np.column_stack([bursts(t_emg, BURSTS[c], rng) for c in channels])
    names = model.mtu_names
    weights = np.zeros((len(names), len(channels)))
    for i, m in enumerate(names):
        for ch, w in MAPPING.get(m, [(m, 1.0)]):
            weights[i, channels.index(ch)] = w
    L, R = geometry(names, knee_rad, ankle_rad)
    dof_index = {"knee_angle_r": 0, "ankle_angle_r": 1}
    arms = np.zeros((len(t_kin), len(names), len(model.dofs)))
    for k, dof in enumerate(model.dofs):
        for m in dof.mtus:
            arms[:, names.index(m), k] = R[:, names.index(m), dof_index[dof.name]]
    inputs = TrialInputs(name="walk", mtu_names=names, dof_names=model.dof_names, excitation_time=t_emg,
                         excitation=envelopes @ weights.T, time=t_kin, mtu_length=L, moment_arms=arms,
                         dmoment_arms=np.zeros_like(arms))
    out = simulate(inputs, model, tendon="elastic", activation_model="exponential")
    moments = out["joint_moments"] + MOMENT_NOISE_NM * rng.standard_normal(out["joint_moments"].shape)
    out_dir.mkdir(parents=True, exist_ok=True)
    note = f"synthetic example made by tools/make_example_data.py (deterministic, seed {SEED})"
    write_sto(out_dir / "walk_ik.mot", t_kin, np.column_stack([np.zeros_like(t_kin), np.degrees(knee_rad), ankle]),
              ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"], name="Coordinates", in_degrees=True,
              comments=[note, "Angles are in degrees (OpenSim gait2392 coordinates)."])
    write_sto(out_dir / "walk_excitations.sto", t_emg, envelopes, channels, name="Normalized EMG Linear Envelopes",
              comments=[note])
    write_sto(out_dir / "walk_id.sto", t_kin, moments, [f"{d}_moment" for d in model.dof_names],
              name="Inverse Dynamics Generalized Forces", comments=[note, f"joint moments + {MOMENT_NOISE_NM} N*m noise"])
    # an isometric posture for the CST-driven example (setups/cst_isometric_example.xml)
    t_iso = np.round(np.arange(0, 6.0 + 1e-9, 0.01), 6)
    write_sto(out_dir / "isometric_ik.mot", t_iso,
              np.column_stack([np.zeros_like(t_iso), np.full_like(t_iso, -10.0), np.zeros_like(t_iso)]),
              ["hip_flexion_r", "knee_angle_r", "ankle_angle_r"], name="Coordinates", in_degrees=True,
              comments=[note, "isometric: knee 10 deg flexion, ankle neutral"])
    truth = {
        "generator": "tools/make_example_data.py", "seed": SEED, "tendon": "elastic", "activation": "exponential",
        "geometry": "cubic interpolant of OpenSim 4.6 gait2392 path lengths (opensim-reference/mtu_grid_gait2392.csv)",
        "model": "models/lower_limb_knee_ankle_r.xml", "moment_noise_std_nm": MOMENT_NOISE_NM,
        "cycle_s": CYCLE_S, "fs_kinematics_hz": FS_KIN, "fs_emg_hz": FS_EMG, "mapping": MAPPING,
        "peak_abs_moment_nm": {d: float(np.abs(out["joint_moments"][:, k]).max()) for k, d in enumerate(model.dof_names)},
        "n_failed_equilibria": int(out["n_failed"]),
    }
    (out_dir / "ground_truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    print(json.dumps(truth["peak_abs_moment_nm"]), "failed equilibria:", truth["n_failed_equilibria"])


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
