"""walk36 <-> walk45 with the tendon slack lengths narrowed or fixed (docs/calibration.md "Rounds 10-11").

    python studies/walk_tendon_slack.py      # about 30 s; needs ../shared/data

Each fold of setups/calibrate_gait_ceinms_rt_walk36_walk45.xml's leave-one-trial-out is a
one-trial calibration, so this tests, on data independent of CEINMS' test trials, whether per-MTU
tendon slack lengths fitted on one trial transfer: the setup as shipped (+-15 %), +-5 %, and not
calibrated. One JSON line per variant (held-out knee and ankle R²).
"""
from __future__ import annotations

import copy
import sys
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "studies"))

from walk_force_velocity import print_held_out  # noqa: E402

from nmsctl.setup.calibrate_xml import read_calibration_setup  # noqa: E402


def main() -> None:
    setup = read_calibration_setup(REPO / "setups" / "calibrate_gait_ceinms_rt_walk36_walk45.xml",
                                   results_dir="/tmp/nmsctl-walk-tendon-slack")
    cache: dict = {}
    for label in ("as shipped (+-15 %)", "+-5 %", "not calibrated"):
        s = copy.deepcopy(setup)
        st = s.steps[0]
        if label == "+-5 %":
            st.parameters = [replace(p, lo=0.95, hi=1.05) if p.name == "tendonSlackLength" else p for p in st.parameters]
        elif label == "not calibrated":
            st.parameters = [p for p in st.parameters if p.name != "tendonSlackLength"]
        print_held_out(label, s, cache)


if __name__ == "__main__":
    main()
