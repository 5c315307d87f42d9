"""The chapter's example end to end through the CLI: simulate -> decompose -> analyze -> run.

The shipped setups (setups/ankle_*.xml) are run as they are, in a copy of the repository layout
under tmp_path (results/ is where they write; models/ is linked), with a shorter recording
(8 s, 30 units per muscle) to keep the test's time modest.
"""
from __future__ import annotations

import shutil

import pandas as pd
import pytest
from click.testing import CliRunner

from nmsctl.cli.main import cli

SETUPS = ["ankle_decompose.xml", "ankle_truth.xml", "ankle_mu_twitch.xml", "ankle_cst.xml"]


def _run(*args):
    r = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
    assert r.exit_code == 0, r.output
    return r


@pytest.mark.slow
def test_ankle_example_end_to_end(tmp_path, repo):
    (tmp_path / "setups").mkdir()
    for s in SETUPS:
        shutil.copy(repo / "setups" / s, tmp_path / "setups" / s)
    (tmp_path / "models").symlink_to(repo / "models")
    R = tmp_path / "results" / "ankle_example"
    _run("-q", "simulate", "ankle", "-o", R / "data", "--duration", 8, "--units", 30)
    _run("-q", "decompose", tmp_path / "setups" / "ankle_decompose.xml")
    _run("-q", "analyze", "units", R / "decomposition", "-o", R / "units")
    _run("-q", "analyze", "coherence", R / "decomposition", "-o", R / "coherence", "--iterations", 20)
    _run("-q", "analyze", "twitch", R / "decomposition", "--properties", R / "units" / "unit_properties.csv",
         "-o", R / "twitch")
    for s in SETUPS[1:]:
        _run("-q", "run", tmp_path / "setups" / s)

    units = pd.read_csv(R / "units" / "unit_properties.csv", comment="#")
    assert set(units.muscle) == {"tibialis_anterior", "soleus", "medial_gastrocnemius"}
    assert units.groupby("muscle").size().min() >= 8
    assert units.rt_pct_max.notna().all() and units.cv_m_s.notna().mean() > 0.8
    # planted: soleus and gastrocnemius share a 1-5 Hz input, tibialis anterior does not
    bands = pd.read_csv(R / "coherence" / "coherence_bands.csv", comment="#").set_index(["pair", "band"])
    syn = bands.loc[("medial_gastrocnemius:soleus", "delta")]
    assert syn.fraction_above_cl >= 0.6 and syn.area_above_cl > 0.5
    for pair in ("medial_gastrocnemius:tibialis_anterior", "soleus:tibialis_anterior"):
        assert bands.loc[(pair, "delta")].area_above_cl < 0.2 * syn.area_above_cl

    import sys
    sys.path.insert(0, str(repo / "tools"))
    from compare_ankle_example import compare

    res = compare(R)
    print("\nankle example (8 s):", {k: {q: round(v, 3) for q, v in res[k].items() if q != "activation_r2"}
                                   for k in ("mu_twitch", "cst")})
    assert res["mu_twitch"]["moment_r2"] > 0.95 and res["mu_twitch"]["stiffness_r2"] > 0.93
    assert res["truth_moment_range_nm"][0] < -50 and res["truth_moment_range_nm"][1] > 10  # both directions
