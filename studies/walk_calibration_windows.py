"""walk36 <-> walk45: whether a longer calibration window predicts the other walk better.

    python studies/walk_calibration_windows.py [8-18 8-28 8-38]     # about 1-2 min per window

Each variant calibrates (setups/calibrate_gait_ceinms_rt_walk36_walk45.xml's step and options) on
one walk's window and scores the other walk on two fixed windows: 8-18 s (as the pinned table)
and 40-58 s (never calibrated on). One JSON line per window (README "Calibration that
generalises"). Needs ../shared/data.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nmsctl.calibration.calibrate import calibrate, score  # noqa: E402
from nmsctl.setup.calibrate_xml import read_calibration_setup  # noqa: E402

SCORED = ((8.0, 18.0), (40.0, 58.0))


def main(argv) -> None:
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__)
        return
    setup = read_calibration_setup(REPO / "setups" / "calibrate_gait_ceinms_rt_walk36_walk45.xml",
                                   results_dir="/tmp/nmsctl-walk-windows")
    setup = replace(setup, leave_one_trial_out=False, validation_trials=[])
    trials = {t.name: t for t in setup.trials}
    windows = [tuple(map(float, w.split("-"))) for w in (argv or ["8-18", "8-28", "8-38"])]
    cache: dict = {}  # loaded inputs, keyed by trial name: every window gets its own name
    for w in windows:
        row = {"window": w}
        for a, b in (("walk36", "walk45"), ("walk45", "walk36")):
            t0 = time.perf_counter()
            train = replace(trials[a], time_range=w, name=f"{a}_{w[0]:g}_{w[1]:g}")
            res = calibrate(replace(setup, trials=[train]), cache=cache, identify=False)
            row[f"{a} seconds"] = round(time.perf_counter() - t0, 1)
            for ev in SCORED:
                held = replace(trials[b], time_range=ev, name=f"{b}_{ev[0]:g}_{ev[1]:g}")
                scores = score(setup, res.model, [held], cache=cache)[held.name]
                row[f"{a}->{b} {ev[0]:g}-{ev[1]:g} s"] = {d: round(m["r2"], 3) for d, m in scores.items()}
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
