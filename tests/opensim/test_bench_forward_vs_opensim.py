"""The side-by-side benchmark runs and reports what it claims (tiny sizes; needs opensim)."""
from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from conftest import REPO

needs_opensim = pytest.mark.skipif(importlib.util.find_spec("opensim") is None,
                                   reason="needs the opensim package (pip install 'nmsctl[opensim]')")


@needs_opensim
def test_timed_equilibrium_times_the_same_work_as_static_equilibrium():
    from nmsctl.opensim_bridge import static_equilibrium, timed_equilibrium

    rng = np.random.default_rng(3)
    m, n = 3, 5
    params = {"max_isometric_force": rng.uniform(500, 3000, m), "optimal_fiber_length": rng.uniform(0.05, 0.1, m),
              "tendon_slack_length": rng.uniform(0.2, 0.3, m), "pennation_angle_at_optimal": rng.uniform(0, 0.3, m),
              "max_contraction_velocity": np.full(m, 10.0)}
    a = rng.uniform(0.1, 0.9, (n, m))
    lmt = params["tendon_slack_length"] * 1.01 + params["optimal_fiber_length"] * rng.uniform(0.7, 1.3, (n, m))
    ref = static_equilibrium("DeGrooteFregly2016Muscle", params, a, lmt)
    timed = timed_equilibrium("DeGrooteFregly2016Muscle", params, a, lmt)
    assert timed["calls"] == n * m
    assert timed["failed"] == int((~ref["converged"]).sum())
    assert 0 < timed["cpu_seconds"] and 0 < timed["seconds"] < 5
    assert timed["ns_per_call"] == pytest.approx(timed["seconds"] / (n * m) * 1e9)


@needs_opensim
def test_benchmark_reports_every_case(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    import bench_forward_vs_opensim as bench

    fig = bench.main(["--frames", "400", "--opensim-frames", "2"])
    for label in ("ceinms", "degroote", "thelen", "millard"):
        for key in ("nmsctl_1t_ns_best", "nmsctl_1t_cpu_ns_best", "opensim_ns_best", "opensim_cpu_ns_best",
                    "ratio_1t_best", "ratio_1t_cpu_best"):
            assert fig[f"{label}_{key}"] > 0, (label, key)
        assert fig[f"{label}_nmsctl_failed"] == 0
        assert fig[f"{label}_nmsctl_40mtu_1t_ns_best"] > 0 and fig[f"{label}_ratio_40mtu_1t_info"] > 0
        assert fig[f"{label}_ratio_1t_best"] == pytest.approx(
            fig[f"{label}_opensim_ns_best"] / fig[f"{label}_nmsctl_1t_ns_best"], rel=0.01)
    assert fig["min_ratio_best"] == min(v for k, v in fig.items() if "_ratio_" in k and k.endswith("t_best"))
    assert len(fig["load_before"]) == 3
    sys.modules.pop("bench_forward_vs_opensim", None)
    sys.modules.pop("bench_mtu", None)  # main() sets its frame count
