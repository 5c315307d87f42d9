"""Neural-data-driven end to end: HD-EMG -> decomposition -> CST -> activation -> ankle moment.

The synthetic recording in example_data/ has ground-truth discharges; the moment that the
decoded units' CST produces must match the moment that the true CST produces.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from conftest import REPO

from nmsctl.cli.main import cli
from nmsctl.io.sto import read_table, write_sto
from nmsctl.pipeline import run_setup
from nmsctl.setup.run_xml import read_run_setup


@pytest.mark.slow
def test_decoded_cst_drives_the_model_like_the_true_spikes(tmp_path):
    r = CliRunner().invoke(cli, ["-q", "decompose", str(REPO / "setups" / "decompose_example.xml"), "-o", str(tmp_path / "dec")])
    assert r.exit_code == 0, r.output
    decoded = read_table(tmp_path / "dec" / "cst.sto")
    # the true CST from the simulator's ground truth, on the same samples
    truth = pd.read_csv(REPO / "example_data" / "hdemg_example_truth.csv", comment="#")
    true_cst = np.zeros_like(decoded.time)
    np.add.at(true_cst, truth["sample"].to_numpy(), 1.0)
    write_sto(tmp_path / "true_cst.sto", decoded.time, true_cst[:, None], ["tibialis_anterior"], name="cst")
    text = (REPO / "setups" / "cst_isometric_example.xml").read_text()
    text = text.replace("../models/", f"{REPO}/models/").replace("../example_data/", f"{REPO}/example_data/")
    moments = {}
    for label, cst in (("decoded", tmp_path / "dec" / "cst.sto"), ("true", tmp_path / "true_cst.sto")):
        setup = tmp_path / f"{label}.xml"
        setup.write_text(text.replace("../results/decompose_example/cst.sto", str(cst)))
        (res,) = run_setup(read_run_setup(setup))
        moments[label] = res.arrays["joint_moments"][:, 0]
    dec, true = moments["decoded"], moments["true"]
    assert true.max() > 3.0  # tibialis anterior: a dorsiflexion (positive) moment
    assert np.corrcoef(dec, true)[0, 1] > 0.9
    # decoded units are a subset of the active pool, so the decoded CST is scaled by its own max
    assert abs(dec.mean() / true.mean() - 1) < 0.35
