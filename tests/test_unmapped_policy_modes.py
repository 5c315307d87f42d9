"""<unmappedMTUs> with every <mode> type: "zero" keeps those MTUs silent, "synthesise" makes them.

The two policies are promised to differ (docs/lab-data.md): "zero" is no excitation, passive force
only; "synthesise" is an excitation made by the closed-loop mode. A closed-loop mode must not
synthesise an MTU that policy="zero" holds at zero (its default lists predict every MTU without a
recorded excitation).
"""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from badinput import edit, error_text, invoke
from test_unmapped_mtus import _no_channels

CLOSED_LOOP = ["hybrid", "synergyExtrapolation", "emgAssisted", "staticOptimisation"]


def _run(tmp_path, policy, mode):
    run_xml = _no_channels(tmp_path)
    edit(run_xml, "<excitations file=\"emg.sto\" type=\"envelope\">",
         '<excitations file="emg.sto" type="envelope"><mtu name="flexor"><channel>flexr</channel></mtu>')
    edit(run_xml, "</nmsctlRun>", f'<unmappedMTUs policy="{policy}"/>{mode}</nmsctlRun>')
    code, out = invoke("run", run_xml)
    assert code == 0, out
    with h5py.File(tmp_path / "out" / "results.h5") as h5:
        names = [str(n) for n in h5["t1"].attrs["mtu_names"]]
        role = h5["t1"]["closed_loop_role"][()]
        x = h5["t1"]["closed_loop_excitation"][()]
    return names, role, x, out


@pytest.mark.parametrize("kind", [k for k in CLOSED_LOOP if k != "synergyExtrapolation"])
def test_zero_policy_holds_the_unmapped_at_zero_in_closed_loop(tmp_path, kind):
    names, role, x, out = _run(tmp_path, "zero", f'<mode type="{kind}"/>')
    ext = names.index("extensor")
    assert role[ext] == 0, role  # fixed, not synthesised
    assert np.all(x[:, ext] == 0), float(x[:, ext].max())
    assert "get zero excitation" in out


@pytest.mark.parametrize("kind", CLOSED_LOOP)
def test_synthesise_policy_makes_the_unmapped_in_closed_loop(tmp_path, kind):
    names, role, x, _ = _run(tmp_path, "synthesise", f'<mode type="{kind}"/>')
    ext = names.index("extensor")
    assert role[ext] == 2, role
    assert x[:, ext].max() > 0.01


def test_zero_policy_and_an_explicit_prediction(tmp_path):
    """An MTU named in <predictedMTUs> is synthesised: the setup's explicit list wins."""
    names, role, x, _ = _run(tmp_path, "zero", '<mode type="hybrid"><predictedMTUs>extensor</predictedMTUs></mode>')
    assert role[names.index("extensor")] == 2


def test_zero_policy_leaves_synergy_extrapolation_nothing_to_predict(tmp_path):
    """The only MTU without a recorded excitation is held at zero: a clear error, not a synthesis."""
    run_xml = _no_channels(tmp_path)
    edit(run_xml, "<excitations file=\"emg.sto\" type=\"envelope\">",
         '<excitations file="emg.sto" type="envelope"><mtu name="flexor"><channel>flexr</channel></mtu>')
    edit(run_xml, "</nmsctlRun>", '<unmappedMTUs policy="zero"/><mode type="synergyExtrapolation"/></nmsctlRun>')
    error_text(*invoke("run", run_xml), "(1 measured, 0 predicted (held at zero by <unmappedMTUs policy=\"zero\">: "
               "extensor; policy=\"synthesise\" predicts them))")
