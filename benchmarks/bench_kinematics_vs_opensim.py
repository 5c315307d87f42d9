"""MTU lengths + moment arms per pose: nmsctl's B-splines against OpenSim 4.6 on the same poses.

Run ``python benchmarks/bench_kinematics_vs_opensim.py [--surrogate [FILE]]`` (needs the
``opensim`` package and ../shared/data). The case of issue 3: the 22 knee/ankle MTUs of the scaled
Rajagopal model (``walk-rajagopal2016/subject_walk_scaled.osim``), lengths and moment arms about
knee_angle_r and ankle_angle_r, on the poses of its walking trial (``coordinates.sto``).

1. ``nmsctl import`` of those MTUs (5-degree nodes, OpenSim-sampled), timed;
2. nmsctl: lengths + moment arms of all MTUs over the trial as ``nmsctl run`` computes them
   (:func:`~nmsctl.kinematics.evaluate_bspline` per spline group, gathered into (poses, MTUs) and
   (poses, MTUs, DOFs) arrays), and over the trial repeated to 10,000 poses; best and median of
   repeats, all threads and one thread (on a shared machine the one-thread figure is steadier);
3. OpenSim: ``Muscle.getLength`` (+ ``computeMomentArm`` about both coordinates) per pose on a
   subset of the same poses (coupled ``knee_angle_r_beta`` set with the knee);
4. with ``--surrogate``: OpenSim's own polynomial path surrogate (``PolynomialPathFitter`` ->
   ``FunctionBasedPath``; fitting takes about 4 minutes here, or give the FunctionBasedPathSet
   XML it wrote) on the same poses.

Prints the figures; the last line is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
OSIM = SHARED / "walk-rajagopal2016" / "subject_walk_scaled.osim"
TRIAL = SHARED / "walk-rajagopal2016" / "coordinates.sto"
MUSCLES = ["bflh_r", "bfsh_r", "edl_r", "ehl_r", "fdl_r", "fhl_r", "gaslat_r", "gasmed_r", "grac_r", "perbrev_r",
           "perlong_r", "recfem_r", "sart_r", "semimem_r", "semiten_r", "soleus_r", "tfl_r", "tibant_r", "tibpost_r",
           "vasint_r", "vaslat_r", "vasmed_r"]
DOFS = ["knee_angle_r", "ankle_angle_r"]
OPENSIM_POSES = 200
LONG_POSES = 10_000
REPEATS = 30


def best_of(func, repeats):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        func()
        out.append(time.perf_counter() - t0)
    return min(out), float(np.median(out))


def trial_poses():
    import warnings

    from nmsctl.io.sto import read_table

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its nColumns header is stale; the data are fine
        t = read_table(TRIAL)
    q = np.column_stack([t.column(d) for d in DOFS])
    return np.radians(q) if t.in_degrees else q


def surrogate_timing(poses, fbp_file=None):
    """Ms per pose of OpenSim's FunctionBasedPath surrogate (fitting it first when no file)."""
    import opensim as osim

    model = osim.Model(str(OSIM))
    fs = model.updForceSet()
    for i in range(fs.getSize() - 1, -1, -1):
        if fs.get(i).getName() not in MUSCLES:
            fs.remove(i)
    model.initSystem()
    fit_s = None
    if fbp_file is None:
        out = Path(tempfile.mkdtemp(prefix="nmsctl_ppf_"))
        table = osim.TimeSeriesTable()
        labels = osim.StdVectorString()
        cs = model.getCoordinateSet()
        names = []
        for i in range(cs.getSize()):
            c = cs.get(i)
            if not c.get_locked():
                labels.append(c.getAbsolutePathString() + "/value")
                names.append(c.getName())
        table.setColumnLabels(labels)
        for k, (qk, qa) in enumerate(poses[::5]):
            vals = [qk if n in ("knee_angle_r", "knee_angle_r_beta") else qa if n == "ankle_angle_r" else 0.0
                    for n in names]
            table.appendRow(0.001 * k, osim.RowVector(vals))
        table.addTableMetaDataString("inDegrees", "no")
        fitter = osim.PolynomialPathFitter()
        fitter.setModel(osim.ModelProcessor(model))
        fitter.setCoordinateValues(osim.TableProcessor(table))
        fitter.setOutputDirectory(str(out))
        fitter.setMaximumPolynomialOrder(5)
        fitter.setNumSamplesPerFrame(5)
        fitter.setNumParallelThreads(os.cpu_count() or 1)
        t0 = time.perf_counter()
        fitter.run()
        fit_s = time.perf_counter() - t0
        fbp_file = next(out.glob("*_FunctionBasedPathSet.xml"))
    mp = osim.ModelProcessor(model)
    mp.append(osim.ModOpReplacePathsWithFunctionBasedPaths(str(fbp_file)))
    fm = mp.process()
    state = fm.initSystem()
    cs = fm.getCoordinateSet()
    knee, ankle, beta = cs.get("knee_angle_r"), cs.get("ankle_angle_r"), cs.get("knee_angle_r_beta")
    mus = [fm.getMuscles().get(n) for n in MUSCLES]
    sub = poses[:: max(1, poses.shape[0] // OPENSIM_POSES)][:OPENSIM_POSES]
    t0 = time.perf_counter()
    for qk, qa in sub:
        knee.setValue(state, float(qk), False)
        beta.setValue(state, float(qk), False)
        ankle.setValue(state, float(qa), False)
        fm.realizePosition(state)
        for m in mus:
            m.getLength(state)
            m.computeMomentArm(state, knee)
            m.computeMomentArm(state, ankle)
    return (time.perf_counter() - t0) / sub.shape[0] * 1e3, fit_s


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--surrogate", nargs="?", const="fit", default=None,
                    help="also time OpenSim's polynomial path surrogate (fit it, ~4 min, or give its FunctionBasedPathSet XML)")
    args = ap.parse_args(argv)
    from nmsctl.importers import import_osim
    from nmsctl.kinematics import SplineGrid, evaluate_bspline
    from nmsctl.opensim_bridge import OpenSimPaths, require_opensim

    osim = require_opensim("the OpenSim benchmark")
    poses = trial_poses()
    lo, hi = poses.min(axis=0), poses.max(axis=0)
    ranges = {d: (float(lo[j]) - math.radians(5), float(hi[j]) + math.radians(5)) for j, d in enumerate(DOFS)}
    t0 = time.perf_counter()
    res = import_osim(OSIM, DOFS, muscles=MUSCLES, ranges=ranges, validation_poses=0)
    import_s = time.perf_counter() - t0
    model = res.model
    groups = [(SplineGrid(g.dofs, g.lower, g.upper, g.n_nodes), np.ascontiguousarray(g.coefficients),
               [model.mtu_names.index(m) for m in g.mtus], [DOFS.index(d) for d in g.dofs])
              for g in model.spline_groups]

    def evaluate(q):
        """What nmsctl run does per trial: every group, gathered in model MTU and DOF order."""
        lengths = np.empty((q.shape[0], len(model.mtus)))
        arms = np.zeros((q.shape[0], len(model.mtus), len(DOFS)))
        for grid, coef, rows, cols in groups:
            L, R, _ = evaluate_bspline(grid, coef, q[:, cols], derivatives=1)
            lengths[:, rows] = L
            for j, c in enumerate(cols):
                arms[:, rows, c] = R[:, :, j]
        return lengths, arms

    long_poses = np.tile(poses, (int(math.ceil(LONG_POSES / poses.shape[0])), 1))[:LONG_POSES]
    evaluate(poses)  # warm-up: JIT compile or load the cache

    figures = {"model": OSIM.name, "n_mtus": len(model.mtus), "n_dofs": len(DOFS), "trial_poses": int(poses.shape[0]),
               "spline_groups": [("+".join(g.dofs), len(g.mtus)) for g in model.spline_groups],
               "import_s": round(import_s, 2), "threads": numba.get_num_threads(), "cpus": os.cpu_count(),
               "opensim_version": getattr(osim, "__version__", "")}
    max_threads = numba.get_num_threads()
    for threads in sorted({max_threads, 1}, reverse=True):
        numba.set_num_threads(threads)
        for label, q in (("trial", poses), ("10k", long_poses)):
            best, median = best_of(lambda: evaluate(q), REPEATS)
            us = best / q.shape[0] * 1e6
            figures[f"nmsctl_us_per_pose_{label}_{threads}thr"] = round(us, 4)
            figures[f"nmsctl_us_per_pose_{label}_{threads}thr_median"] = round(median / q.shape[0] * 1e6, 4)
            print(f"nmsctl B-splines, {threads} thread(s), {label:>5s} ({q.shape[0]} poses): {us:8.4f} us/pose "
                  f"(median {median / q.shape[0] * 1e6:.4f}) lengths + moment arms of {len(model.mtus)} MTUs x 2 DOFs")
    numba.set_num_threads(max_threads)

    paths = OpenSimPaths(OSIM, MUSCLES, DOFS)
    sub = poses[:: max(1, poses.shape[0] // OPENSIM_POSES)][:OPENSIM_POSES]
    geo_ma = paths.timed_path_evaluation(sub, moment_arms=True) * 1e3
    geo_l = paths.timed_path_evaluation(sub, moment_arms=False) * 1e3
    figures["opensim_ms_per_pose_length_momentarm"] = round(geo_ma, 4)
    figures["opensim_ms_per_pose_length_only"] = round(geo_l, 4)
    print(f"OpenSim GeometryPath ({sub.shape[0]} poses): {geo_ma:.3f} ms/pose with computeMomentArm, "
          f"{geo_l:.4f} ms/pose lengths only")
    ours = min(figures[f"nmsctl_us_per_pose_trial_{t}thr"] for t in {max_threads, 1}) * 1e-3  # ms
    figures["speedup_vs_opensim_geometry"] = round(geo_ma / ours)
    surrogate_ms, fit_s = None, None
    if args.surrogate:
        surrogate_ms, fit_s = surrogate_timing(poses, None if args.surrogate == "fit" else args.surrogate)
        figures["opensim_surrogate_ms_per_pose"] = round(surrogate_ms, 4)
        if fit_s is not None:
            figures["opensim_surrogate_fit_s"] = round(fit_s, 1)
        print(f"OpenSim FunctionBasedPath surrogate: {surrogate_ms:.4f} ms/pose"
              + (f" (fit in {fit_s:.0f} s)" if fit_s else ""))
    ref_ms = surrogate_ms if surrogate_ms is not None else 0.12  # fastest figure measured here (docs)
    figures["speedup_vs_opensim_surrogate"] = round(ref_ms / ours)
    figures["surrogate_reference"] = "measured now" if surrogate_ms is not None else "0.12 ms/pose (reference-systems.md, fastest)"
    print(f"speed-up: {figures['speedup_vs_opensim_geometry']}x vs OpenSim's path geometry, "
          f"{figures['speedup_vs_opensim_surrogate']}x vs its polynomial surrogate ({figures['surrogate_reference']})")
    figures["target_met"] = bool(ours * 1e3 <= 1.0 and figures["speedup_vs_opensim_surrogate"] >= 100)
    figures["machine"] = platform.processor() or platform.machine()
    return figures


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])))
