"""walk36 <-> walk45 with the force-velocity deviation scaled (docs/calibration.md "Round 8", checked afterwards).

    python studies/walk_force_velocity.py          # about 1 min on 2 shared cores; needs ../shared/data

setups/calibrate_gait_ceinms_rt_walk36_walk45.xml's model uses the analytic Thelen 2003 curves.
Their force-velocity formula is scaled exactly, fv -> 1 + kappa (fv - 1) (the ``forceVelocityScale``
curve parameter, as ``<forceVelocityScale>`` in a calibration setup does). For comparison with
the first check (made before the analytic sets took the scale) the tool also runs the sampled
variant: the curve sampled on a dense grid over [-1.1, 1.1], given as points and scaled; the
sampled curve's largest deviation from the analytic one is printed.
Each variant is calibrated on one walk and scores the other (the setup's leave-one-trial-out):
the setup as shipped, kappa 0.5, and kappa 0.5 with one calibrated maximum contraction velocity
(5-20 l0/s) and one damping (0-0.1) for all MTUs (as the CEINMS test-data default). One JSON
line per variant.
"""
from __future__ import annotations

import copy
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nmsctl.calibration.calibrate import CalibrationResult, validate  # noqa: E402
from nmsctl.calibration.parameters import ParameterSpec  # noqa: E402
from nmsctl.mtu.curves import Curve  # noqa: E402
from nmsctl.pipeline import curve_set  # noqa: E402
from nmsctl.setup.calibrate_xml import read_calibration_setup  # noqa: E402


def sampled_force_velocity(model, n=4001):
    """The model's force-velocity curve as points on [-1.1, 1.1] (a dense grid and the curve's own
    knots there), and the largest deviation on [-1, 1] of their spline from the curve.
    """
    fv = curve_set(model).force_velocity
    x = np.union1d(np.linspace(-1.1, 1.1, n), fv.x[(fv.x > -1.1) & (fv.x < 1.1)])
    v = np.linspace(-1.0, 1.0, 100001)
    return (x, fv(x)), float(np.max(np.abs(Curve(x, fv(x))(v) - fv(v))))


def main(argv) -> None:
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__)
        return
    setup = read_calibration_setup(REPO / "setups" / "calibrate_gait_ceinms_rt_walk36_walk45.xml",
                                   results_dir="/tmp/nmsctl-walk-fv")
    (x, y), err = sampled_force_velocity(setup.model)
    print(json.dumps({"sampled_force_velocity_points": int(x.size), "max_deviation_on_[-1,1]": err}), flush=True)
    points = replace(setup.model, curves={**setup.model.curves, "forceVelocity": (x, y)})
    velocity = [ParameterSpec("maxContractionVelocity", "global", 5.0, 20.0, mode="absolute"),
                ParameterSpec("damping", "global", 0.0, 0.1, mode="absolute")]
    variants = {"as shipped": (setup.model, []), "kappa 0.5": (setup.model.with_force_velocity_scale(0.5), []),
                "kappa 0.5 + velocity and damping": (setup.model.with_force_velocity_scale(0.5), velocity),
                "kappa 0.5, sampled points (first check)": (points.with_force_velocity_scale(0.5), [])}
    cache: dict = {}
    for label, (model, extra) in variants.items():
        s = copy.deepcopy(setup)
        s.model = model
        s.steps[0].parameters = s.steps[0].parameters + extra
        print_held_out(label, s, cache)


def print_held_out(label, setup, cache) -> None:
    """One JSON line: the setup's leave-one-trial-out held-out R² per trial and DOF, with the time."""
    t = time.perf_counter()
    loto = validate(setup, CalibrationResult(model=setup.model), cache=cache)["leave_one_trial_out"]
    print(json.dumps({"variant": label, "seconds": round(time.perf_counter() - t, 1),
                      "load_1min": round(os.getloadavg()[0], 2),
                      "held_out_r2": {tr: {d: round(m["r2"], 3) for d, m in dd.items()} for tr, dd in loto.items()}}),
          flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
