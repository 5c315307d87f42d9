"""Agreement of nmsctl's CEINMS 0.9 compatibility mode with the CEINMS 0.9 binary's outputs.

Runs setups/ceinms09_testdata*.xml (all five trials, three subjects) and compares every frame
with ../shared/data/ceinms09-reference/out_<subject>/<trial>/. Prints a markdown table
(max |Δ activation|, max |Δ moment| / range of the reference moment per DOF, max |Δ force|) and,
with --default, the same for nmsctl's default (EMG-rate filter) on the same inputs.

    PYTHONPATH=. python studies/ceinms09_agreement.py [--default]
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nmsctl import pipeline  # noqa: E402
from nmsctl.io.ceinms_outputs import read_ceinms_outputs  # noqa: E402
from nmsctl.setup.run_xml import read_run_setup  # noqa: E402

REF = REPO / ".." / "shared" / "data" / "ceinms09-reference"
SETUPS = {"uncal": "ceinms09_testdata_uncalibrated.xml", "ref2015": "ceinms09_testdata.xml",
          "cal": "ceinms09_testdata_cal09.xml"}


def agreement(subject: str, compatibility: str | None = "ceinms09"):
    """Rows (subject, trial, max|Δa|, {dof: max|ΔM|/range}, max|ΔF| [N], max|ΔM| [N·m])."""
    setup = read_run_setup(REPO / "setups" / SETUPS[subject])
    setup.compatibility = compatibility
    rows = []
    for trial in setup.trials:
        res = pipeline.run_trial(setup, trial, setup.model)
        ref = read_ceinms_outputs(REF / f"out_{subject}" / trial.name, res.mtu_names, res.dof_names)
        assert np.allclose(ref["time"], res.time, atol=1e-9)
        da = float(np.abs(res.arrays["activation"] - ref["activation"]).max())
        dm = np.abs(res.arrays["joint_moments"] - ref["joint_moments"])
        rel = {d: float(dm[:, k].max() / np.ptp(ref["joint_moments"][:, k])) for k, d in enumerate(res.dof_names)}
        df = float(np.abs(res.arrays["force"] - ref["force"]).max())
        rows.append((subject, trial.name, da, rel, df, float(dm.max())))
    return rows


def main(argv):
    compat = None if "--default" in argv else "ceinms09"
    print(f"mode: {compat or 'nmsctl default (EMG-rate filter)'}")
    rows = [r for s in SETUPS for r in agreement(s, compat)]
    dofs = list(rows[0][3])
    print("| subject | trial | max abs Δa | " + " | ".join(f"{d} ΔM/range" for d in dofs) + " | max ΔF [N] | max ΔM [N·m] |")
    print("|---|---|---|" + "---|" * len(dofs) + "---|---|")
    for s, t, da, rel, df, dm in rows:
        print(f"| {s} | {t} | {da:.2e} | " + " | ".join(f"{rel[d]:.2e}" for d in dofs) + f" | {df:.3g} | {dm:.3g} |")
    worst_a = max(r[2] for r in rows)
    worst_m = max(max(r[3].values()) for r in rows)
    print(f"worst: max abs Δa = {worst_a:.3g}, max ΔM/range = {worst_m:.3g}")


if __name__ == "__main__":
    main(sys.argv[1:])
