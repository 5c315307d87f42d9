"""Muscles without an EMG channel: <unmappedMTUs policy="error|zero|synthesise"/>.

Default "error": one problem naming the policy element and listing the MTUs once. "zero": no
excitation (passive force only), said once per trial. "synthesise": a closed-loop mode (hybrid,
synergy extrapolation...) makes their excitations, whatever its <predictedMTUs> say. On the real
Rajagopal 2016 walk: a model of 22 MTUs and 10 EMG channels, with no <mtu> line for the four MTUs
that no channel records (docs/lab-data.md).
"""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from badinput import edit, error_text, invoke, setup_in
from conftest import REPO, shared_path
from minimal import _sto

T_EMG = np.arange(0, 1.0 + 1e-9, 0.001)


def _no_channels(tmp_path):
    """The minimal set-up whose EMG file has neither MTU's channel (and no mapping)."""
    run_xml = setup_in(tmp_path)
    edit(run_xml, '<mtu name="extensor"><channel weight="1">ext</channel></mtu>', "")
    env = np.column_stack([0.2 + 0.2 * np.sin(2 * np.pi * T_EMG) ** 2, 0.3 + 0.1 * np.cos(2 * np.pi * T_EMG)])
    _sto(tmp_path / "emg.sto", "emg", ["flexr", "quad"], T_EMG, env)
    return run_xml


def test_default_is_one_problem_listing_the_mtus(tmp_path):
    run_xml = _no_channels(tmp_path)
    out = error_text(*invoke("run", run_xml, "--check"),
                     "run.xml:8: <unmappedMTUs>: 2 of the model's MTUs have no EMG channel (no <mtu> mapping in "
                     "<excitations> and no channel of their name in emg.sto): flexor (did you mean channel 'flexr'?), "
                     "extensor; map them in <excitations>",
                     '<unmappedMTUs policy="zero"/> (no excitation: passive force only) or policy="synthesise"')
    assert out.count("\n") == 1 and out.count("extensor") == 1  # one line, each MTU once


def test_zero_policy(tmp_path):
    run_xml = _no_channels(tmp_path)
    edit(run_xml, "<excitations file=\"emg.sto\" type=\"envelope\">",
         '<excitations file="emg.sto" type="envelope"><mtu name="flexor"><channel>flexr</channel></mtu>')
    edit(run_xml, "</nmsctlRun>", '<unmappedMTUs policy="zero"/></nmsctlRun>')
    code, out = invoke("run", run_xml)
    assert code == 0, out
    assert "t1: 1 MTUs without an EMG channel get zero excitation (<unmappedMTUs policy=\"zero\">, run.xml line " \
           "15), so passive force only: extensor" in out
    with h5py.File(tmp_path / "out" / "results.h5") as h5:
        names = [str(n) for n in h5["t1"].attrs["mtu_names"]]
        exc = h5["t1"]["excitation"][()]
    assert np.all(exc[:, names.index("extensor")] == 0) and exc[:, names.index("flexor")].max() > 0.3
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())["trials"]["t1"]
    assert m["excitations"]["unmapped_mtus"] == {"policy": "zero", "mtus": ["extensor"]}


def test_synthesise_needs_a_closed_loop_mode(tmp_path):
    run_xml = _no_channels(tmp_path)
    edit(run_xml, "</nmsctlRun>", '<unmappedMTUs policy="synthesise"/></nmsctlRun>')
    error_text(*invoke("run", run_xml, "--check"), "<unmappedMTUs>: policy=\"synthesise\" needs a closed-loop mode "
               "that synthesises excitations (hybrid, synergyExtrapolation, emgAssisted, staticOptimisation), but this "
               "setup has no <mode> (open loop)")
    edit(run_xml, "</nmsctlRun>", '<mode type="openLoop"/></nmsctlRun>')
    error_text(*invoke("run", run_xml, "--check"), 'but this setup has <mode type="openLoop">')


@pytest.mark.parametrize("mode", ["<mode type=\"hybrid\"/>",
                                  "<mode type=\"hybrid\"><predictedMTUs>flexor</predictedMTUs></mode>"],
                         ids=["default-lists", "explicit-predicted"])
def test_synthesise_in_hybrid_mode(tmp_path, mode):
    """The MTU without a channel is synthesised, also when <predictedMTUs> does not list it."""
    run_xml = _no_channels(tmp_path)
    edit(run_xml, "<excitations file=\"emg.sto\" type=\"envelope\">",
         '<excitations file="emg.sto" type="envelope"><mtu name="flexor"><channel>flexr</channel></mtu>')
    edit(run_xml, "</nmsctlRun>", f'<unmappedMTUs policy="synthesise"/>{mode}</nmsctlRun>')
    code, out = invoke("run", run_xml)
    assert code == 0, out
    with h5py.File(tmp_path / "out" / "results.h5") as h5:
        names = [str(n) for n in h5["t1"].attrs["mtu_names"]]
        role = h5["t1"]["closed_loop_role"][()]
        x = h5["t1"]["closed_loop_excitation"][()]
    assert role[names.index("extensor")] == 2  # synthesised
    assert x[:, names.index("extensor")].max() > 0.01


def test_resolve_lists_adds_the_unmapped_to_explicit_predictions():
    from nmsctl.closedloop import resolve_lists
    from nmsctl.model import ModeSpec

    exc = np.array([[0.2, 0.0, 0.3], [0.4, 0.0, 0.1]])
    spec = ModeSpec(kind="hybrid", predicted=["a"])
    tracked, predicted = resolve_lists(spec, ["a", "b", "c"], exc, synthesise=["b"])
    assert predicted.tolist() == [0, 1] and tracked.tolist() == []
    tracked, predicted = resolve_lists(ModeSpec(kind="hybrid"), ["a", "b", "c"], exc)
    assert predicted.tolist() == [1]


# ---------------------------------------------------------------------------------------------
# Rajagopal 2016: 22 MTUs, 10 channels

ZERO = REPO / "setups" / "walk_rajagopal2016_22mtus_zero.xml"
HYBRID = REPO / "setups" / "walk_rajagopal2016_22mtus_hybrid.xml"
UNMAPPED = ["edl_r", "ehl_r", "iliacus_r", "psoas_r"]
#: R² per DOF (open loop 18 MTUs, setups/walk_rajagopal2016_uncalibrated.xml: knee -37.129, ankle
#: -6.431, hip -24.476); figures of docs/lab-data.md
PINNED = {
    "zero": {"knee_angle_r": -37.129, "ankle_angle_r": -6.431, "hip_flexion_r": -24.219},
    "hybrid": {"knee_angle_r": -37.129, "ankle_angle_r": -4.895, "hip_flexion_r": -8.466},
    "synergyExtrapolation": {"knee_angle_r": -37.129, "ankle_angle_r": -4.995, "hip_flexion_r": -14.052},
}


def _metrics(out):
    return json.loads((out / "metrics.json").read_text())["trials"]["walk"]


@pytest.mark.requires_data
def test_rajagopal_setups_write_no_mtu_line():
    shared_path("walk-rajagopal2016", "electromyography.sto")
    from nmsctl.setup.run_xml import read_run_setup

    for path in (ZERO, HYBRID):
        assert "<mtu " not in path.read_text()
        setup = read_run_setup(path)
        assert len(setup.model.mtus) == 22
        assert sorted(set(setup.model.mtu_names) - set(setup.trials[0].excitations.mapping)) == UNMAPPED


@pytest.mark.requires_data
def test_rajagopal_default_policy_lists_the_four_mtus_once(tmp_path):
    shared_path("walk-rajagopal2016", "electromyography.sto")
    text = ZERO.read_text().replace('  <unmappedMTUs policy="zero"/>\n', "")
    text = text.replace('"../', f'"{REPO}/').replace(">../", f">{REPO}/").replace(
        'file="walk_rajagopal2016_emg_map.xml"', f'file="{REPO}/setups/walk_rajagopal2016_emg_map.xml"')
    (tmp_path / "s.xml").write_text(text)
    out = error_text(*invoke("run", tmp_path / "s.xml", "--check"),
                     "<unmappedMTUs>: 4 of the model's MTUs have no EMG channel (no <mtu> mapping in <excitations> "
                     "and no channel of their name in electromyography.sto): edl_r, ehl_r, iliacus_r, psoas_r; ")
    assert out.count("\n") == 1


@pytest.mark.requires_data
def test_rajagopal_open_loop_zero(tmp_path):
    shared_path("walk-rajagopal2016", "electromyography.sto")
    code, out = invoke("run", ZERO, "-o", tmp_path / "out")
    assert code == 0, out
    m = _metrics(tmp_path / "out")
    assert m["excitations"]["unmapped_mtus"] == {"policy": "zero", "mtus": UNMAPPED}
    assert "4 MTUs without an EMG channel get zero excitation" in out
    for dof, r2 in PINNED["zero"].items():
        assert m["dofs"][dof]["r2"] == pytest.approx(r2, abs=0.02), dof


@pytest.mark.slow
@pytest.mark.requires_data
@pytest.mark.parametrize("kind", ["hybrid", "synergyExtrapolation"])
def test_rajagopal_synthesise(tmp_path, kind):
    """The four MTUs are synthesised; the 18 recorded ones keep their excitations (no knee MTU is
    synthesised, so the knee is the open loop's). Hip flexion gains most: iliacus and psoas are
    its main flexors.
    """
    shared_path("walk-rajagopal2016", "electromyography.sto")
    setup = HYBRID
    if kind != "hybrid":
        text = HYBRID.read_text().replace('<mode type="hybrid"/>', f'<mode type="{kind}"/>')
        text = text.replace('"../', f'"{REPO}/').replace(">../", f">{REPO}/").replace(
            'file="walk_rajagopal2016_emg_map.xml"', f'file="{REPO}/setups/walk_rajagopal2016_emg_map.xml"')
        setup = tmp_path / "s.xml"
        setup.write_text(text)
    code, out = invoke("run", setup, "-o", tmp_path / "out")
    assert code == 0, out
    m = _metrics(tmp_path / "out")
    with h5py.File(tmp_path / "out" / "results.h5") as h5:
        names = [str(n) for n in h5["walk"].attrs["mtu_names"]]
        role = h5["walk"]["closed_loop_role"][()]
    assert sorted(n for n, r in zip(names, role, strict=True) if r == 2) == UNMAPPED
    for dof, r2 in PINNED[kind].items():
        assert m["dofs"][dof]["r2"] == pytest.approx(r2, abs=0.05), dof
        assert m["dofs"][dof]["open_loop_r2"] == pytest.approx(PINNED["zero"][dof], abs=0.02), dof


# ------------------------------------------------------------
# <unmappedMTUs> with every <mode> type: "zero" keeps those MTUs silent, "synthesise" makes them.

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
