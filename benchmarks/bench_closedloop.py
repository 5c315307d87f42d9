"""Frames per second of the closed-loop modes (static optimisation, EMG-assisted, hybrid, synergy
extrapolation) on CEINMS' own test data (34 MTUs, 4 DOFs, CEINMS' calibrated subject, stiff
tendon) and on gait-ceinms-rt walk45 (11 MTUs, 2 DOFs, CEINMS-RT's calibrated subject).

Run ``python benchmarks/bench_closedloop.py`` from the repository (reads ``../shared/data``).
After a warm-up (numba compile or cache load), for each mode it times, best of ``REPEATS``:

- ``solver``: the per-frame solver alone (:func:`nmsctl.closedloop.solve_frames`) over the five
  CEINMS trials (640 frames), wall clock and process CPU time (one thread: the solver is serial);
- ``total``: :func:`nmsctl.closedloop.run_closed_loop` (force tables, solve, full forward model)
  given the open-loop arrays.

Synergy extrapolation solves one problem per trial (not per frame); its figure is total only.
The machine load (``os.getloadavg``) is printed: on a shared machine wall-clock figures vary by
several times; CPU-time figures less so. The last line is one JSON object of the figures.
"""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nmsctl import closedloop as cl  # noqa: E402
from nmsctl import pipeline  # noqa: E402
from nmsctl.model import ModeSpec  # noqa: E402
from nmsctl.setup.run_xml import read_run_setup  # noqa: E402

REPEATS = 3


def trials(setup_file):
    s = read_run_setup(REPO / "setups" / setup_file)
    model = s.model.subset(s.dofs) if s.dofs else s.model
    out = []
    for tr in s.trials:
        inp = pipeline.load_trial(s, tr, model)
        out.append((inp, pipeline.simulate(inp, model, tendon=s.tendon, activation_model=s.activation)))
    return s, model, out


def best(fn):
    walls, cpus = [], []
    for _ in range(REPEATS):
        w, c = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus)


def main():
    if not (REPO / ".." / "shared" / "data" / "gait-ceinms-testdata").exists():
        print("needs ../shared/data/gait-ceinms-testdata")
        return 1
    s, model, data = trials("ceinms_testdata_hybrid.xml")
    n_frames = sum(inp.time.size for inp, _ in data)
    modes = {
        "hybrid": s.mode,  # CEINMS' execution_hybrid.xml: 32 adjusted + 2 synthesised MTUs
        "emgAssisted": ModeSpec(kind="emgAssisted", moment_weight=1, tracking_weight=2, excitation_weight=3),
        "staticOptimisation": ModeSpec(kind="staticOptimisation", moment_weight=1, excitation_weight=1),
        "synergyExtrapolation": ModeSpec(kind="synergyExtrapolation", moment_weight=1, excitation_weight=0,
                                         predicted=["psoas_r", "illiacus_r"], synergies=4),
    }
    load0 = os.getloadavg()[0]
    figures = {"n_frames": n_frames, "n_mtus": len(model.mtus), "n_dofs": len(model.dofs)}
    for name, spec in modes.items():
        run = lambda: [cl.run_closed_loop(inp, model, spec, ol) for inp, ol in data]  # noqa: E731
        outs = run()  # warm-up (compile / cache)
        wall, cpu = best(run)
        fig = {"total_frames_per_s": n_frames / wall, "total_frames_per_s_cpu": n_frames / cpu}
        if "_problem" in outs[0]:
            problems = [o["_problem"] for o in outs]
            wall_s, cpu_s = best(lambda: [cl.solve_frames(p) for p in problems])
            fig.update(solver_frames_per_s=n_frames / wall_s, solver_frames_per_s_cpu=n_frames / cpu_s,
                       n_free=int(problems[0].free.size),
                       median_iterations=float(np.median(np.concatenate([o["_solution"]["iterations"] for o in outs]))))
        r2 = []
        for (inp, _), o in zip(data, outs):
            rec = inp.recorded_moments
            r2.append(1 - np.nansum((o["joint_moments"] - rec) ** 2, 0) / np.nansum((rec - np.nanmean(rec, 0)) ** 2, 0))
        fig["mean_r2_per_dof"] = dict(zip(model.dof_names, np.round(np.mean(r2, 0), 3).tolist()))
        figures[name] = fig
        print(f"{name:22s} " + "  ".join(f"{k} {v:.0f}" if isinstance(v, float) and k.endswith("_s") or
                                          k.endswith("_cpu") else f"{k} {v}" for k, v in fig.items()))
    # walk45, 11 MTUs x 2 DOFs, two channels withheld and synthesised
    s2, model2, data2 = trials("gait_ceinms_rt_walk_ceinms_rt_calibrated.xml")
    inp, ol = data2[[tr.name for tr in s2.trials].index("walk45")]
    spec = ModeSpec(kind="hybrid", moment_weight=1, tracking_weight=2, excitation_weight=3,
                    predicted=["tib_ant_r", "med_gas_r"],
                    tracked=[m for m in inp.mtu_names if m not in ("tib_ant_r", "med_gas_r")])
    out = cl.run_closed_loop(inp, model2, spec, ol)
    wall_s, cpu_s = best(lambda: cl.solve_frames(out["_problem"]))
    figures["walk45_hybrid"] = {"n_frames": int(inp.time.size), "n_mtus": len(inp.mtu_names),
                                "solver_frames_per_s": inp.time.size / wall_s,
                                "solver_frames_per_s_cpu": inp.time.size / cpu_s}
    print(f"walk45 hybrid           {inp.time.size} frames, solver {inp.time.size / wall_s:.0f} frames/s "
          f"({inp.time.size / cpu_s:.0f} per CPU second)")
    figures["load_average_1min"] = [load0, os.getloadavg()[0]]
    print(f"load average (1 min) {load0:.1f} -> {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
