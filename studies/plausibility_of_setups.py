"""The plausibility report of every shipped calibration setup (issue 22, docs/calibration.md).

    nice python studies/plausibility_of_setups.py                # every setups/calibrate_*.xml (a few min)
    nice python studies/plausibility_of_setups.py calibrate_example_walk36.xml

Each setup is calibrated as ``nmsctl calibrate`` does (its steps, optimiser and trials; its
``<validation>`` folds and ``<uncertainty>`` replicates are not run: they do not change the
calibrated model) and its plausibility report (:mod:`nmsctl.calibration.plausibility`) computed
on its calibration trials. Prints one line per setup, then one JSON object (also written to
``studies/tables/plausibility_of_setups.json``) with, per setup, the warnings, the number of
parameters at a bound, the fibre operating range over all MTUs, the largest passive force and
the per-MTU rows. Needs ../shared/data.
"""
from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "studies" / "tables"


def report(name: str) -> dict:
    """Calibrate ``setups/<name>`` and return its plausibility summary."""
    from nmsctl.calibration.calibrate import calibrate
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    s = read_calibration_setup(REPO / "setups" / name, results_dir="/tmp/nmsctl-plausibility")
    s = replace(s, validation_trials=[], leave_one_trial_out=False, uncertainty={})
    t0, c0, load0 = time.perf_counter(), time.process_time(), os.getloadavg()[0]
    res = calibrate(s)
    p = res.plausibility
    rows = p["mtus"]
    worst_passive = max(rows, key=lambda r: r["passive_peak_share"])
    return {"setup": name, "trials": [t.name for t in s.trials], "n_parameters": p["n_parameters"],
            "n_at_bound": len(p["at_bound"]), "warnings": p["warnings"],
            "fibre_p01_min": min(r["fibre_length_p01"] for r in rows),
            "fibre_p99_max": max(r["fibre_length_p99"] for r in rows),
            "passive_peak": {k: worst_passive[k] for k in ("mtu", "passive_peak_n", "passive_peak_share",
                                                            "activation_at_passive_peak")},
            "tendon_strain_at_fmax": p["tendon_strain_at_fmax"], "mtus": rows,
            "seconds": round(time.perf_counter() - t0, 1), "cpu_seconds": round(time.process_time() - c0, 1),
            "load_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}


def main() -> None:
    names = sys.argv[1:] or sorted(p.name for p in (REPO / "setups").glob("calibrate_*.xml"))
    out_path = RESULTS / "plausibility_of_setups.json"
    out = json.loads(out_path.read_text()) if out_path.exists() else {}
    for name in names:
        r = report(name)
        out[name] = r
        print(f"{name}: {r['n_at_bound']} of {r['n_parameters']} at a bound, fibres {r['fibre_p01_min']:.2f}-"
              f"{r['fibre_p99_max']:.2f} l0, passive peak {r['passive_peak']['mtu']} {r['passive_peak']['passive_peak_n']:.0f} N "
              f"({r['passive_peak']['passive_peak_share']:.2f} F_iso); {len(r['warnings'])} warnings "
              f"({r['seconds']} s, load {r['load_1min'][0]})", flush=True)
        for w in r["warnings"]:
            print(f"    {w}", flush=True)
        RESULTS.mkdir(parents=True, exist_ok=True)
        out_path.write_text(json.dumps(out, indent=1, default=float) + "\n")
    print(json.dumps({k: {x: v[x] for x in ("n_at_bound", "n_parameters", "fibre_p01_min", "fibre_p99_max")}
                      | {"warnings": len(v["warnings"])} for k, v in out.items()}, default=float))


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    main()
