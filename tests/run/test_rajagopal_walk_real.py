"""OpenSim's Rajagopal 2016 walk (../shared/data/walk-rajagopal2016) EMG-driven, uncalibrated.

``setups/walk_rajagopal2016_uncalibrated.xml``: one gait cycle, the 18 right-leg MTUs of
``models/rajagopal2016_knee_ankle_hip_r.xml`` that the 10 EMG channels drive, elastic tendon. A
third subject, lab and model, run as a check (nothing was chosen on it). The moments are 3-6x too
large (the envelopes are normalised to this trial's maxima: README "Validation"), so R² is far
below 0 while the correlation is high; both are pinned so that a numerical change shows up.
"""
from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from conftest import REPO, shared_path

from nmsctl.cli.main import cli
from nmsctl.setup.run_xml import read_run_setup

SETUP = REPO / "setups" / "walk_rajagopal2016_uncalibrated.xml"
# dof -> (R², Pearson r), uncalibrated, force-velocity curve as imported
PINNED = {  # with the model's own Millard2012 curves, sampled from OpenSim at import
    "knee_angle_r": (-37.129, 0.840),
    "ankle_angle_r": (-6.431, 0.945),
    "hip_flexion_r": (-24.476, 0.568),
}


@pytest.mark.requires_data
def test_every_model_mtu_has_an_explicit_channel_map():
    """The model's MTU names are not the EMG file's channel names: each MTU is mapped in the setup
    (an unmapped MTU would silently look for a channel of its own name)."""
    shared_path("walk-rajagopal2016", "electromyography.sto")
    setup = read_run_setup(SETUP)
    (trial,) = setup.trials
    mapped = set(trial.excitations.mapping)
    assert mapped == {m.name for m in setup.model.mtus}
    assert len(mapped) == 18


@pytest.mark.requires_data
def test_rajagopal_walk_uncalibrated_pinned(tmp_path):
    shared_path("walk-rajagopal2016", "electromyography.sto")
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["run", str(SETUP), "-o", str(out)])
    assert r.exit_code == 0, r.output
    trial = json.loads((out / "metrics.json").read_text())["trials"]["walk"]
    assert trial["n_failed_equilibria"] == 0
    assert trial["time_range_s"] == pytest.approx([0.45, 1.799])
    assert trial["n_frames"] == 1350
    print()
    for dof, (r2, pearson) in PINNED.items():
        m = trial["dofs"][dof]
        print(f"walk  {dof:14s} R2 {m['r2']:8.3f}  r {m['pearson_r']:6.3f}  RMSE {m['rmse']:6.1f} N*m")
        assert m["r2"] == pytest.approx(r2, abs=0.02), dof
        assert m["pearson_r"] == pytest.approx(pearson, abs=0.005), dof
    assert set(trial["dofs"]) == set(PINNED)
