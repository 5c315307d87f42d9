"""nmsctl's elastic-tendon forward model next to OpenSim 4.6's computeEquilibrium, in one run.

Run ``PYTHONPATH=. python benchmarks/bench_forward_vs_opensim.py [--frames N] [--opensim-frames K]``.

Same muscles and inputs for both: the 10 lower-limb muscles of ``benchmarks/bench_mtu.py``
(OpenSim's scaled Rajagopal 2016 parameters, ``opensim-reference/params.csv``) with its bursty
activations and MTU lengths. For each curve set:

* nmsctl: ``solve_elastic`` with its defaults (offline velocity passes), on N frames
  (default 100,000), 1 and 2 numba threads, best and median of 5 after a warm-up (and, for
  information, one pass on one thread: the work closest to one static equilibrium);
* OpenSim: ``computeEquilibrium`` of the matching muscle class on the first K frames (default
  300) of the same inputs — ``Millard2012EquilibriumMuscle`` for CEINMS' curves,
  ``DeGrooteFregly2016Muscle`` and ``Thelen2003Muscle``, and Millard's own curves sampled from
  OpenSim against ``Millard2012EquilibriumMuscle`` (the like-for-like pairing) — best and median of 3 runs; only the
  equilibrium calls are timed (:func:`nmsctl.opensim_bridge.timed_equilibrium`).

For information (not the target), the same muscles four times over on a quarter of the frames
(as many muscle-frames; a whole-limb model's worth of MTUs, where the vector equilibrium kernel
runs): ``*_40mtu_*`` figures.

The CEINMS case uses CEINMS' activation-dependent optimal fibre length (15 %) and damping 0.1;
the OpenSim-class cases use 0 for both (as OpenSim's models). It prints ns per muscle-frame, the
ratios OpenSim / nmsctl (the target of issue 9 is >= 100 for every curve set), the machine load
(``os.getloadavg``) before and after; the last line is one JSON object of every figure.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_mtu import make_inputs  # noqa: E402

from nmsctl.mtu.curves import CurveSet  # noqa: E402
from nmsctl.mtu.dynamics import MTUParameters, solve_elastic  # noqa: E402
from nmsctl.opensim_bridge import timed_equilibrium  # noqa: E402

#: (label, nmsctl curve set, OpenSim class, CEINMS-style l0(a) and damping); "millard2012" is
#: OpenSim's own Millard curves sampled into point curves (as ``import-osim`` does)
CASES = [
    ("ceinms", "ceinms", "Millard2012EquilibriumMuscle", True),
    ("degroote", "deGrooteFregly2016", "DeGrooteFregly2016Muscle", False),
    ("thelen", "thelen2003", "Thelen2003Muscle", False),
    ("millard", "millard2012", "Millard2012EquilibriumMuscle", False),
]


def _curves(name: str, os_params: dict) -> CurveSet:
    """A named set, or Millard's curves sampled from a muscle of OpenSim's equilibrium model."""
    if name != "millard2012":
        return CurveSet.named(name)
    from nmsctl.mtu.curves import Curve
    from nmsctl.mtu.model_inputs import _CURVE_ATTRS
    from nmsctl.opensim_bridge import _equilibrium_model, millard_point_curves

    model = _equilibrium_model("Millard2012EquilibriumMuscle", os_params, 1, None)
    points, _ = millard_point_curves(model[2][0])
    return CurveSet.ceinms_default().with_overrides(
        name="millard2012-sampled", **{_CURVE_ATTRS[k]: Curve(x, y, name=k) for k, (x, y) in points.items()})
REPEATS = 5
OPENSIM_REPEATS = 3


def _with(params: MTUParameters, ceinms_like: bool) -> MTUParameters:
    return MTUParameters.from_arrays(
        optimal_fibre_length=params.optimal_fibre_length, pennation_at_optimal=params.pennation_at_optimal,
        tendon_slack_length=params.tendon_slack_length, max_isometric_force=params.max_isometric_force,
        max_contraction_velocity=params.max_contraction_velocity,
        damping=0.1 if ceinms_like else 0.0, percentage_change=0.15 if ceinms_like else 0.0)


def _tiled(params: MTUParameters, k: int) -> MTUParameters:
    """The MTUs of ``params`` repeated ``k`` times."""
    keys = ("optimal_fibre_length", "pennation_at_optimal", "tendon_slack_length", "max_isometric_force",
            "max_contraction_velocity", "damping", "percentage_change")
    return MTUParameters.from_arrays(**{key: np.tile(np.asarray(getattr(params, key)), k) for key in keys})


def _time(func, repeats):
    """Wall and process-CPU times of ``repeats`` calls [s]."""
    wall = np.empty(repeats)
    cpu = np.empty(repeats)
    for i in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        func()
        wall[i] = time.perf_counter() - t0
        cpu[i] = time.process_time() - c0
    return wall, cpu


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--opensim-frames", type=int, default=300)
    args = ap.parse_args(argv)
    import bench_mtu
    bench_mtu.N_FRAMES = args.frames
    base, t, act, lmt = make_inputs(np.random.default_rng(11))
    m = base.n_mtus
    k = min(args.opensim_frames, args.frames)
    os_params = {"max_isometric_force": np.asarray(base.max_isometric_force),
                 "optimal_fiber_length": np.asarray(base.optimal_fibre_length),
                 "tendon_slack_length": np.asarray(base.tendon_slack_length),
                 "pennation_angle_at_optimal": np.asarray(base.pennation_at_optimal),
                 "max_contraction_velocity": np.asarray(base.max_contraction_velocity)}
    threads_max = numba.get_num_threads()
    fig = {"n_mtus": m, "n_frames": args.frames, "opensim_frames": k, "cpus": os.cpu_count(),
           "load_before": [round(x, 2) for x in os.getloadavg()]}
    print(f"load average before: {fig['load_before']}  ({os.cpu_count()} CPUs)")
    for label, curve_name, os_class, ceinms_like in CASES:
        params = _with(base, ceinms_like)
        curves = _curves(curve_name, {k: v[:1] for k, v in os_params.items()})
        solve_elastic(t[:200], act[:200], lmt[:200], params, curves)  # warm-up (JIT cache, threads)
        for threads in sorted({1, min(2, threads_max)}):
            numba.set_num_threads(threads)
            state = solve_elastic(t, act, lmt, params, curves)
            wall, cpu = _time(lambda: solve_elastic(t, act, lmt, params, curves), REPEATS)
            best, med = wall.min() / (m * args.frames) * 1e9, np.median(wall) / (m * args.frames) * 1e9
            fig[f"{label}_nmsctl_{threads}t_ns_best"] = round(best, 1)
            fig[f"{label}_nmsctl_{threads}t_ns_median"] = round(med, 1)
            if threads == 1:
                # CPU time of the (single-threaded) solve: what the work costs, descheduling aside
                fig[f"{label}_nmsctl_1t_cpu_ns_best"] = round(cpu.min() / (m * args.frames) * 1e9, 1)
            fig[f"{label}_nmsctl_passes"] = state.n_passes
            fig[f"{label}_nmsctl_failed"] = state.n_failed
        # one equilibrium pass (zero velocity is not used: the stiff-tendon velocity is), the
        # work closest to one static computeEquilibrium; for information, not the target
        numba.set_num_threads(1)
        _, cpu1 = _time(lambda: solve_elastic(t, act, lmt, params, curves, max_passes=1), 3)
        fig[f"{label}_nmsctl_1pass_1t_cpu_ns_best"] = round(cpu1.min() / (m * args.frames) * 1e9, 1)
        # for information: a whole-limb model's worth of MTUs (the same muscles 4 times, a quarter
        # of the frames: the same muscle-frames), where the vector equilibrium kernel runs
        wide = _tiled(params, 4)
        n4 = max(2, args.frames // 4)
        a4, l4 = np.tile(act[:n4], (1, 4)), np.tile(lmt[:n4], (1, 4))
        for threads in sorted({1, min(2, threads_max)}):
            numba.set_num_threads(threads)
            solve_elastic(t[:n4], a4, l4, wide, curves)
            wall4, _ = _time(lambda: solve_elastic(t[:n4], a4, l4, wide, curves), 3)
            fig[f"{label}_nmsctl_{4 * m}mtu_{threads}t_ns_best"] = round(wall4.min() / (4 * m * n4) * 1e9, 1)
        numba.set_num_threads(threads_max)
        runs = [timed_equilibrium(os_class, os_params, act[:k], lmt[:k]) for _ in range(OPENSIM_REPEATS)]
        ns = np.array([r["ns_per_call"] for r in runs])
        fig[f"{label}_opensim_class"] = os_class
        fig[f"{label}_opensim_ns_best"] = round(float(ns.min()), 1)
        fig[f"{label}_opensim_ns_median"] = round(float(np.median(ns)), 1)
        fig[f"{label}_opensim_failed"] = runs[0]["failed"]
        cpu_os = min(r["cpu_ns_per_call"] for r in runs)
        fig[f"{label}_opensim_cpu_ns_best"] = round(cpu_os, 1)
        fig[f"{label}_ratio_1t_cpu_best"] = round(cpu_os / fig[f"{label}_nmsctl_1t_cpu_ns_best"], 1)
        fig[f"{label}_ratio_1pass_1t_cpu"] = round(cpu_os / fig[f"{label}_nmsctl_1pass_1t_cpu_ns_best"], 1)
        for threads in sorted({1, min(2, threads_max)}):
            # for information (not in min_ratio_best): the 4 m MTU case
            fig[f"{label}_ratio_{4 * m}mtu_{threads}t_info"] = round(
                ns.min() / fig[f"{label}_nmsctl_{4 * m}mtu_{threads}t_ns_best"], 1)
        for threads in sorted({1, min(2, threads_max)}):
            # best vs best and median vs median (the machine is shared: both vary)
            fig[f"{label}_ratio_{threads}t_best"] = round(ns.min() / fig[f"{label}_nmsctl_{threads}t_ns_best"], 1)
            fig[f"{label}_ratio_{threads}t_median"] = round(
                float(np.median(ns)) / fig[f"{label}_nmsctl_{threads}t_ns_median"], 1)
        print(f"{label:>9s}: nmsctl {fig[f'{label}_nmsctl_1t_ns_best']:7.1f} ns (1 thread, best; median "
              f"{fig[f'{label}_nmsctl_1t_ns_median']:.1f}), {fig.get(f'{label}_nmsctl_2t_ns_best', float('nan')):7.1f} ns "
              f"(2 threads; median {fig.get(f'{label}_nmsctl_2t_ns_median', float('nan')):.1f}), "
              f"{fig[f'{label}_nmsctl_passes']} passes | OpenSim {os_class} {ns.min():8.0f} ns (median "
              f"{np.median(ns):.0f}) | ratio 1t {fig[f'{label}_ratio_1t_best']:.0f}x, "
              f"2t {fig.get(f'{label}_ratio_2t_best', float('nan')):.0f}x | CPU time: nmsctl "
              f"{fig[f'{label}_nmsctl_1t_cpu_ns_best']:.1f} ns, OpenSim {cpu_os:.0f} ns, ratio "
              f"{fig[f'{label}_ratio_1t_cpu_best']:.0f}x (one pass {fig[f'{label}_nmsctl_1pass_1t_cpu_ns_best']:.1f} ns, "
              f"{fig[f'{label}_ratio_1pass_1t_cpu']:.0f}x) | {4 * m} MTUs: "
              f"{fig[f'{label}_nmsctl_{4 * m}mtu_1t_ns_best']:.1f} ns (1 thread), "
              f"{fig.get(f'{label}_nmsctl_{4 * m}mtu_2t_ns_best', float('nan')):.1f} ns (2 threads)")
    fig["load_after"] = [round(x, 2) for x in os.getloadavg()]
    ratios = [v for key, v in fig.items() if "_ratio_" in key and key.endswith("t_best")]
    fig["min_ratio_best"] = min(ratios)
    fig["target_100x_met_best"] = bool(min(ratios) >= 100)
    cpu_ratios = [v for key, v in fig.items() if key.endswith("_ratio_1t_cpu_best")]
    fig["min_ratio_cpu_best"] = min(cpu_ratios)
    print(f"load average after: {fig['load_after']}; smallest ratio (wall, best vs best) {min(ratios):.0f}x, "
          f"(CPU time, 1 thread) {min(cpu_ratios):.0f}x")
    return fig


if __name__ == "__main__":
    print(json.dumps(main()))
