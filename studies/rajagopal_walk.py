"""OpenSim's Rajagopal 2016 walk through nmsctl, uncalibrated: a check, not used to choose anything.

    python studies/rajagopal_walk.py          # about 1 min on 2 shared cores; needs ../shared/data

Runs ``setups/walk_rajagopal2016_uncalibrated.xml`` (one gait cycle, the 18 right-leg MTUs of
``models/rajagopal2016_knee_ankle_hip_r.xml`` that the 10 EMG channels drive, elastic tendon) with
the model's force-velocity curve as imported (kappa 1), with its deviation from 1 halved
(kappa 0.5, docs/calibration.md "Round 8") and removed (kappa 0; the imported damping is kept). Per DOF:

- ``r2``, ``rmse``: the predicted moment against OpenSim's inverse dynamics, as ``nmsctl run``
  scores it;
- ``best_delay_ms``, ``r2_at_best_delay``: the shift within +/-100 ms of the predicted moment
  that best matches the recorded one (positive: the prediction is early), a timing diagnostic;
- ``best_delay_ms_by_r``, ``r_at_best_delay``: the same shift maximising Pearson's r instead,
  which a wrong magnitude does not distort;
- ``pearson_r``, ``gain``, ``r2_at_gain``: the correlation, the least-squares gain g of the
  prediction onto the recording (min sum (g p - r)^2) and R² of g p. The gain is fitted to this
  trial: it says how far off the magnitude is, it is not a result.

One JSON line per variant, then the largest activation of each MTU (kappa 1).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nmsctl.metrics import pearson_r, r2, rmse  # noqa: E402
from nmsctl.pipeline import load_trial, simulate  # noqa: E402
from nmsctl.setup.run_xml import read_run_setup  # noqa: E402

SETUP = REPO / "setups" / "walk_rajagopal2016_uncalibrated.xml"
MAX_SHIFT_S = 0.1


def best_shift(pred: np.ndarray, rec: np.ndarray, max_shift: int, score=r2) -> tuple[int, float]:
    """The shift (frames) of ``pred`` within ``±max_shift`` that maximises ``score(rec, pred)``
    (R², or Pearson's r) on the overlapping frames, and that score. Positive: ``pred`` delayed
    matches, i.e. it is early.
    """
    best = (0, -np.inf)
    for s in range(-max_shift, max_shift + 1):
        p, r = (pred[:len(pred) - s], rec[s:]) if s >= 0 else (pred[-s:], rec[:len(rec) + s])
        v = float(score(r, p))
        if v > best[1]:
            best = (s, v)
    return best


def scores(time_s: np.ndarray, pred: np.ndarray, rec: np.ndarray, dofs) -> dict:
    """The per-DOF figures of the module docstring, rounded for printing."""
    dt = float(np.median(np.diff(time_s)))
    out = {}
    for d, dof in enumerate(dofs):
        p, r = pred[:, d], rec[:, d]
        s, r2s = best_shift(p, r, int(round(MAX_SHIFT_S / dt)))
        sc, rc = best_shift(p, r, int(round(MAX_SHIFT_S / dt)), score=pearson_r)
        g = float(p @ r / (p @ p))
        out[dof] = {"r2": round(float(r2(r, p)), 3), "rmse": round(float(rmse(r, p)), 1),
                    "best_delay_ms": round(1000 * s * dt, 1), "r2_at_best_delay": round(r2s, 3),
                    "pearson_r": round(float(pearson_r(r, p)), 3),
                    "best_delay_ms_by_r": round(1000 * sc * dt, 1), "r_at_best_delay": round(rc, 3),
                    "gain": round(g, 3),
                    "r2_at_gain": round(float(r2(r, g * p)), 3),
                    "peak_pred": round(float(p[np.argmax(np.abs(p))]), 1),
                    "peak_rec": round(float(r[np.argmax(np.abs(r))]), 1)}
    return out


def main(argv) -> None:
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__)
        return
    setup = read_run_setup(SETUP, results_dir="/tmp/nmsctl-rajagopal-walk")
    (trial,) = setup.trials
    model = setup.model
    first = None
    for label, kappa in (("as imported (kappa 1)", 1.0), ("kappa 0.5", 0.5), ("kappa 0", 0.0)):
        m = model if kappa == 1.0 else model.with_force_velocity_scale(kappa)
        t0 = time.perf_counter()
        inp = load_trial(setup, trial, m)
        out = simulate(inp, m, tendon=setup.tendon, activation_model=setup.activation,
                       tolerance=setup.tolerance)
        row = scores(inp.time, out["joint_moments"], inp.recorded_moments, inp.dof_names)
        print(json.dumps({"variant": label, "seconds": round(time.perf_counter() - t0, 1), "dofs": row}),
              flush=True)
        if first is None:
            first = (inp.mtu_names, out["activation"])
    names, act = first
    print(json.dumps({"max_activation_kappa_1": {n: round(float(a), 3) for n, a in zip(names, act.max(axis=0))}}))


if __name__ == "__main__":
    main(sys.argv[1:])
