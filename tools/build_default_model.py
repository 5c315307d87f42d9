"""Build the embedded default model ``models/lower_limb_knee_ankle_r.xml``.

Geometry: OpenSim 4.6 MTU lengths of gait2392 sampled on a 5-degree grid (knee flexion 0-120 deg,
ankle -40..30 deg, hip 0; ``../shared/data/opensim-reference/mtu_grid_gait2392.csv``), fitted here
with nmsctl's own tensor-product cubic B-splines (nodes every 10 degrees, least squares on the
5-degree samples). Muscle parameters: gait2392 as published with the model (Delp et al. 1990,
Anderson & Pandy 1999; ``../shared/data/gait-ceinms-rt/gait2392.osim``). Activation parameters
(c1, c2, A, EMD) are typical values inside CEINMS' calibration ranges, not subject data.

Run from the repository root:  python tools/build_default_model.py [OUT.xml]
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
from lxml import etree

from nmsctl.kinematics import SplineGrid, evaluate_bspline, fit_bspline
from nmsctl.model import DOF, MTU, Model, SplineGroup
from nmsctl.setup.model_xml import write_model

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
GRID_CSV = SHARED / "opensim-reference" / "mtu_grid_gait2392.csv"
OSIM = SHARED / "gait-ceinms-rt" / "gait2392.osim"
OUT = REPO / "models" / "lower_limb_knee_ankle_r.xml"

ANKLE = ["tib_ant_r", "per_tert_r", "per_brev_r", "per_long_r", "med_gas_r", "lat_gas_r", "soleus_r"]
KNEE = ["rect_fem_r", "vas_med_r", "vas_int_r", "vas_lat_r", "semimem_r", "semiten_r", "bifemlh_r", "bifemsh_r"]
MUSCLES = ANKLE + KNEE
DOFS = ("knee_angle_r", "ankle_angle_r")
#: activation parameters (typical, inside CEINMS' calibration ranges)
ACTIVATION = {"c1": -0.9, "c2": -0.85, "shape_factor": -1.5, "em_delay": 0.015}
SPAN_THRESHOLD_M = 1e-4  # a muscle spans a DOF when its moment arm exceeds 0.1 mm somewhere


def osim_parameters(path: Path, names) -> dict[str, dict[str, float]]:
    """Thelen2003 muscle parameters from an .osim file (plain XML reading)."""
    tree = etree.parse(str(path), etree.XMLParser(resolve_entities=False, no_network=True))
    out = {}
    for el in tree.iter():
        if isinstance(el.tag, str) and el.tag.endswith("Muscle") and el.get("name") in names:
            get = lambda tag, default=None: float(el.findtext(tag, default))  # noqa: E731
            out[el.get("name")] = {
                "max_isometric_force": get("max_isometric_force"),
                "optimal_fibre_length": get("optimal_fiber_length"),
                "tendon_slack_length": get("tendon_slack_length"),
                "pennation_angle": get("pennation_angle_at_optimal"),
                "max_contraction_velocity": get("max_contraction_velocity", "10"),
            }
    missing = set(names) - set(out)
    if missing:
        sys.exit(f"{path}: muscles not found: {sorted(missing)}")
    return out


def main(out=None) -> None:
    grid_df = pd.read_csv(GRID_CSV)
    knee_q = np.radians(np.sort(grid_df["knee_angle_r_deg"].unique()))   # -120..0 deg
    ankle_q = np.radians(np.sort(grid_df["ankle_angle_r_deg"].unique()))  # -40..30 deg
    params = osim_parameters(OSIM, MUSCLES)
    samples, spans = {}, {}
    for name in MUSCLES:
        df = grid_df[grid_df["muscle"] == name].sort_values(["knee_angle_r_deg", "ankle_angle_r_deg"])
        L = df["mtu_length_m"].to_numpy().reshape(len(knee_q), len(ankle_q))
        samples[name] = L
        spans[name] = [d for d, col in zip(DOFS, ("moment_arm_knee_fd_m", "moment_arm_ankle_fd_m"))
                       if df[col].abs().max() > SPAN_THRESHOLD_M]
    groups = []
    for dof_set in (("knee_angle_r",), ("ankle_angle_r",), DOFS):
        members = [m for m in MUSCLES if tuple(spans[m]) == dof_set]
        if not members:
            continue
        lo = [knee_q[0] if d == "knee_angle_r" else ankle_q[0] for d in dof_set]
        hi = [knee_q[-1] if d == "knee_angle_r" else ankle_q[-1] for d in dof_set]
        nodes = [13 if d == "knee_angle_r" else 8 for d in dof_set]  # a node every 10 degrees
        grid = SplineGrid(names=dof_set, lower=np.array(lo), upper=np.array(hi), n_nodes=np.array(nodes))
        if dof_set == DOFS:
            data = np.array([samples[m] for m in members])
            pts = (knee_q, ankle_q)
        elif dof_set == ("knee_angle_r",):
            data = np.array([samples[m][:, 0] for m in members])  # independent of the ankle
            pts = (knee_q,)
        else:
            data = np.array([samples[m][0, :] for m in members])
            pts = (ankle_q,)
        coefs = fit_bspline(grid, data, points=pts)
        mesh = np.stack(np.meshgrid(*pts, indexing="ij"), axis=-1).reshape(-1, len(dof_set))
        L_fit, _, _ = evaluate_bspline(grid, coefs, mesh, derivatives=0)
        rms = np.sqrt(np.mean((L_fit.T - data.reshape(len(members), -1)) ** 2, axis=1))
        groups.append(SplineGroup(dofs=dof_set, lower=grid.lower, upper=grid.upper, n_nodes=grid.n_nodes,
                                  mtus=members, coefficients=coefs, fit_rms_error=rms))
    mtus = [MTU(name=m, c1=ACTIVATION["c1"], c2=ACTIVATION["c2"], shape_factor=ACTIVATION["shape_factor"],
                strength_coefficient=1.0, em_delay=ACTIVATION["em_delay"], damping=0.1, percentage_change=0.15,
                **params[m]) for m in MUSCLES]
    dofs = [DOF(name=d, mtus=[m for m in MUSCLES if d in spans[m]]) for d in DOFS]
    model = Model(name="lower_limb_knee_ankle_r", mtus=mtus, dofs=dofs, curves={}, curve_set="ceinms",
                  activation="exponential", spline_groups=groups,
                  description=("Right leg, knee + ankle: the seven ankle muscles of Sartori et al. (tibialis anterior, "
                               "peroneus tertius/brevis/longus, gastrocnemius medialis/lateralis, soleus) and the main "
                               "knee flexors/extensors. MTU parameters from OpenSim gait2392 (Delp et al. 1990); "
                               "kinematics: cubic B-splines fitted by nmsctl to OpenSim 4.6 path lengths of gait2392 "
                               "(hip at 0 deg); CEINMS default curves; activation parameters are typical values "
                               "within CEINMS calibration ranges."))
    target = Path(out) if out is not None else OUT
    write_model(model, target, provenance={
        "built_by": "python tools/build_default_model.py",
        "geometry": "opensim-reference/mtu_grid_gait2392.csv (OpenSim 4.6, gait2392, 5 deg grid)",
        "parameters": "gait-ceinms-rt/gait2392.osim (Thelen2003Muscle values)",
        "spline_nodes": "every 10 deg (knee 13 nodes, ankle 8 nodes), least squares on 5 deg samples",
    })
    for g in groups:
        for m, r in zip(g.mtus, g.fit_rms_error):
            print(f"{m:12s} {'+'.join(g.dofs):28s} rms fit error {1e3 * r:.3f} mm")
    print(f"wrote {target}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
