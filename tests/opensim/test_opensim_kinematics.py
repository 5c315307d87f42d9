"""B-spline MTU kinematics vs OpenSim 4.6 on the reference grids of ../shared/data/opensim-reference.

``mtu_grid_gait2392.csv`` and ``mtu_grid_subject_walk_scaled.csv`` hold OpenSim's MTU lengths and
moment arms on a 5-degree knee x ankle grid; the ``*_fd_m`` moment arms (-dL/dq, central
differences) are the length-consistent reference. Two checks:

* with OpenSim installed: the importer samples OpenSim itself (2 samples per node interval) on
  a grid whose nodes (4.8 deg apart) fall *between* the CSV points, and the spline is compared
  with the CSV at every grid point; target <= 0.5 mm length and <= 1 mm moment arm away from the
  documented kinks;
* without OpenSim: a spline fitted to the CSV's own 10-degree sub-grid, compared at the held-out
  5-degree points (``subject_walk_scaled``; gait2392 is covered by tests/model/test_kinematics.py).

Documented kinks (README of the data and the .osim files): conditional path-point switches (read
from the .osim: gait2392 gastrocnemii at knee 45 deg, gracilis 25, ...) and, in gait2392, the
quadriceps' moving-point splines at knee 0 and 120 deg (their ends / a knot cluster at 0). Points
within two node spacings (half a cubic B-spline's support) of them are listed separately.
"""
from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
from conftest import shared_path

from nmsctl.kinematics import SplineGrid, evaluate_bspline, fit_bspline

HAVE_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAVE_OPENSIM, reason="needs the opensim package (pip install 'nmsctl[opensim]')")

TOL_LENGTH_MM = 0.5
TOL_ARM_MM = 1.0
NODE_SPACING_DEG = 4.8  # nodes between the 5-degree CSV points (they coincide only at the box ends)

CASES = {
    "gait2392": dict(csv="mtu_grid_gait2392.csv", osim=("opensim-reference", "gait2392_millard2012muscle.osim"),
                     knee_sign=-1.0,  # OpenSim coordinate = -flexion
                     kinks={m: [0.0, 120.0] for m in ("rect_fem_r", "vas_med_r", "vas_int_r", "vas_lat_r")}),
    "subject_walk_scaled": dict(csv="mtu_grid_subject_walk_scaled.csv",
                                osim=("walk-rajagopal2016", "subject_walk_scaled.osim"), knee_sign=1.0, kinks={}),
}


def _grid_table(csv_name):
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(shared_path("opensim-reference", csv_name))
    assert (df["hip_flexion_r_deg"] == 0).all()
    return df


def _kink_mask(flexion_deg, kinks_deg, half_width_deg):
    near = np.zeros(flexion_deg.shape, dtype=bool)
    for k in kinks_deg:
        near |= np.abs(flexion_deg - k) <= half_width_deg + 1e-9
    return near


@pytest.mark.requires_data
@needs_opensim
@pytest.mark.parametrize("case", list(CASES))
def test_bspline_between_nodes_matches_opensim_grid(case):
    from nmsctl.importers import import_osim
    from nmsctl.io.osim import read_osim

    c = CASES[case]
    df = _grid_table(c["csv"])
    osim_path = shared_path(*c["osim"])
    muscles = list(dict.fromkeys(df["muscle"]))
    knee = np.sort(df["knee_angle_r_deg"].unique())
    ankle = np.sort(df["ankle_angle_r_deg"].unique())
    res = import_osim(osim_path, ["knee_angle_r", "ankle_angle_r"], muscles=muscles,
                      ranges={"knee_angle_r": tuple(np.radians([knee[0], knee[-1]])),
                              "ankle_angle_r": tuple(np.radians([ankle[0], ankle[-1]]))},
                      node_spacing=math.radians(NODE_SPACING_DEG), validation_poses=0)
    osim = read_osim(osim_path)
    where = {m: g for g in res.model.spline_groups for m in g.mtus}
    print(f"\n{case}: B-spline (nodes <= {NODE_SPACING_DEG} deg, fitted to OpenSim samples) vs "
          f"{c['csv']} at {len(knee) * len(ankle)} grid points; errors in mm")
    print(f"{'muscle':11s} {'spline':14s} {'max|dL|':>8s} {'max|dr_k|':>9s} {'max|dr_a|':>9s} "
          f"{'|dL| kink':>9s} {'|dr| kink':>9s}  kinks (knee flexion deg)")
    worst = {"length": 0.0, "arm": 0.0}
    for m in muscles:
        d = df[df["muscle"] == m]
        g = where[m]
        i = g.mtus.index(m)
        grid = SplineGrid(g.dofs, g.lower, g.upper, g.n_nodes)
        cols = {"knee_angle_r": np.radians(d["knee_angle_r_deg"].to_numpy()),
                "ankle_angle_r": np.radians(d["ankle_angle_r_deg"].to_numpy())}
        L, r, _ = evaluate_bspline(grid, g.coefficients[i], np.column_stack([cols[x] for x in g.dofs]), derivatives=1)
        r_k = r[:, g.dofs.index("knee_angle_r")] if "knee_angle_r" in g.dofs else np.zeros_like(L)
        r_a = r[:, g.dofs.index("ankle_angle_r")] if "ankle_angle_r" in g.dofs else np.zeros_like(L)
        e_l = np.abs(L - d["mtu_length_m"].to_numpy()) * 1e3
        e_k = np.abs(r_k - d["moment_arm_knee_fd_m"].to_numpy()) * 1e3
        e_a = np.abs(r_a - d["moment_arm_ankle_fd_m"].to_numpy()) * 1e3
        flexion = c["knee_sign"] * d["knee_angle_r_deg"].to_numpy()
        switches = {round(c["knee_sign"] * math.degrees(v), 1) for cn, v in osim.muscles[m].switches
                    if cn == "knee_angle_r" and knee[0] <= math.degrees(v) <= knee[-1]}
        kinks = sorted(set(c["kinks"].get(m, [])) | switches)
        h = NODE_SPACING_DEG
        near = _kink_mask(flexion, kinks, 2 * h) if "knee_angle_r" in g.dofs else np.zeros(flexion.shape, bool)
        far = ~near
        row = (e_l[far].max(), e_k[far].max(), e_a[far].max())
        at = (e_l[near].max() if near.any() else 0.0, max(e_k[near].max(), e_a[near].max()) if near.any() else 0.0)
        worst["length"] = max(worst["length"], row[0])
        worst["arm"] = max(worst["arm"], row[1], row[2])
        print(f"{m:11s} {'+'.join(x.split('_')[0] for x in g.dofs):14s} {row[0]:8.3f} {row[1]:9.3f} {row[2]:9.3f} "
              f"{at[0]:9.3f} {at[1]:9.3f}  {', '.join(f'{k:g}' for k in kinks) or '-'}")
    print(f"worst away from kinks: length {worst['length']:.3f} mm, moment arm {worst['arm']:.3f} mm")
    assert worst["length"] <= TOL_LENGTH_MM
    assert worst["arm"] <= TOL_ARM_MM


@pytest.mark.requires_data
def test_subject_walk_scaled_csv_held_out_points():
    """No OpenSim needed: fit on the CSV's 10-degree sub-grid, test at the 5-degree points between."""
    df = _grid_table("mtu_grid_subject_walk_scaled.csv")
    muscles = list(dict.fromkeys(df["muscle"]))
    knee = np.sort(df["knee_angle_r_deg"].unique())
    ankle = np.sort(df["ankle_angle_r_deg"].unique())

    def table(col):
        out = np.empty((len(muscles), knee.size, ankle.size))
        for i, m in enumerate(muscles):
            piv = df[df["muscle"] == m].pivot(index="knee_angle_r_deg", columns="ankle_angle_r_deg", values=col)
            out[i] = piv.loc[knee, ankle].to_numpy()
        return out

    length, arm_k, arm_a = table("mtu_length_m"), table("moment_arm_knee_fd_m"), table("moment_arm_ankle_fd_m")
    ik, ia = np.arange(0, knee.size, 2), np.arange(0, ankle.size, 2)
    grid = SplineGrid(("knee_angle_r", "ankle_angle_r"), np.radians([knee[0], ankle[0]]),
                      np.radians([knee[-1], ankle[-1]]), [ik.size, ia.size])
    coef = fit_bspline(grid, length[:, ik][:, :, ia], points=(np.radians(knee[ik]), np.radians(ankle[ia])))
    kk, aa = np.meshgrid(knee, ankle, indexing="ij")
    held = np.ones(kk.shape, bool)
    held[np.ix_(ik, ia)] = False
    L, r, _ = evaluate_bspline(grid, coef, np.radians(np.column_stack([kk[held], aa[held]])), derivatives=1)
    e_l = np.abs(L - length[:, held].T) * 1e3
    e_r = np.maximum(np.abs(r[:, :, 0] - arm_k[:, held].T), np.abs(r[:, :, 1] - arm_a[:, held].T)) * 1e3
    print("\nsubject_walk_scaled, 10-deg nodes fitted to the CSV, errors (mm) at the held-out 5-deg points")
    for i, m in enumerate(muscles):
        print(f"{m:11s} max|dL| {e_l[:, i].max():7.3f}  max|dr| {e_r[:, i].max():7.3f}")
    # measured: length <= 0.08 mm everywhere; moment arm <= 0.7 mm except gaslat_r, whose wrapping
    # (double cylinder) bends the path at knee 35-40 deg (2.8 mm there with 10-degree nodes)
    assert e_l.max() <= 0.1
    others = [i for i, m in enumerate(muscles) if m != "gaslat_r"]
    assert e_r[:, others].max() <= 0.8
    assert e_r[:, muscles.index("gaslat_r")].max() <= 3.0
