"""Closed-loop modes (nmsctl.closedloop): box QP, Eq. 1 history, per-frame solver against scipy,
NMF, the <mode> element and CEINMS' execution file, and the real-data figures (CEINMS' test data
in hybrid mode, walk45 with two EMG channels withheld)."""
from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import REPO, shared_path
from minimal import write_minimal
from scipy.optimize import minimize

from nmsctl import activation as act
from nmsctl import closedloop as cl
from nmsctl import metrics, pipeline
from nmsctl.cli.main import cli
from nmsctl.errors import SetupError
from nmsctl.model import ModeSpec
from nmsctl.setup.mode_xml import read_ceinms_execution
from nmsctl.setup.run_xml import read_run_setup


def _scipy_box_qp(H, q, lo, hi):
    r = minimize(lambda z: 0.5 * z @ H @ z + q @ z, (lo + hi) / 2, jac=lambda z: H @ z + q,
                 bounds=list(zip(lo, hi)), method="L-BFGS-B", options=dict(ftol=1e-16, gtol=1e-12, maxiter=20000))
    return r.fun


def test_box_qp_dense_and_low_rank_match_scipy(rng):
    worst = 0.0
    for _ in range(15):
        n = int(rng.integers(2, 36))
        A = rng.normal(size=(4, n)) * rng.uniform(0.01, 100, size=n)   # badly scaled columns, like J
        D = rng.uniform(1e-3, 3, n)
        H = A.T @ A + np.diag(D)
        q = rng.normal(size=n) * rng.uniform(1, 300)
        lo, hi = np.zeros(n), np.ones(n)
        ref = _scipy_box_qp(H, q, lo, hi)
        for solve in ("dense", "lowrank"):
            x = rng.uniform(0, 1, n)
            if solve == "dense":
                cl._box_qp(H, q, lo, hi, x, 400)
            else:
                cl._box_qp_lowrank(D, A, q, lo, hi, x, 400)
            assert np.all(x >= lo) and np.all(x <= hi)
            worst = max(worst, (0.5 * x @ H @ x + q @ x - ref) / max(1.0, abs(ref)))
    assert worst < 1e-9


def _synthetic_problem(rng, *, n=60, m=6, d=2, ratio=4, w=(1.0, 0.5, 2.0), n_pred=2):
    """A per-frame problem with known smooth force tables and a real Eq. 1 history."""
    G = 11
    nodes = np.linspace(0, 1, G)
    fmax = rng.uniform(300, 1500, m)
    curv = rng.uniform(-0.4, 0.4, m)
    base = rng.uniform(0, 50, (n, m))
    force = base[:, :, None] + fmax[None, :, None] * (nodes + curv[:, None] * nodes * (1 - nodes))[None]
    slope = np.broadcast_to(fmax[None, :, None] * (1 + curv[:, None] * (1 - 2 * nodes))[None], force.shape).copy()
    arms = rng.uniform(-0.05, 0.05, (n, m, d))
    t_emg = np.arange(n * ratio) / (100.0 * ratio)
    t = t_emg[ratio - 1::ratio]
    e = np.clip(0.3 + 0.25 * np.sin(2 * np.pi * 1.3 * t_emg[:, None] + rng.uniform(0, 6, m)), 0, 1)
    e[:, m - n_pred:] = 0.0                                      # the predicted MTUs have no EMG
    c1, c2 = rng.uniform(-0.9, -0.2, m), rng.uniform(-0.9, -0.2, m)
    pos = np.interp(t, t_emg, np.arange(t_emg.size))
    u_open = act.twitch_response_at(e, c1, c2, np.zeros(m), pos)[0]
    al, b1, b2 = act.filter_coefficients(c1, c2)
    x_rec = np.column_stack([np.interp(t, t_emg, e[:, j]) for j in range(m)])
    target = rng.uniform(-40, 40, (n, d))
    target[5, 1] = np.nan                                         # a frame without ID for one DOF
    free = np.arange(m)
    tracked = free < m - n_pred
    problem = cl.ClosedLoopProblem(
        mode="hybrid", free=free, tracked=tracked, force_table=np.ascontiguousarray(force), slope_table=slope,
        moment_arms=arms, target=target, u_open=u_open, x_recorded=x_rec, lower=np.zeros((n, m)),
        upper=np.ones((n, m)), beta1=b1, beta2=b2, alpha=al, block=cl.frame_blocks(t_emg, t), weights=w)
    return problem, dict(t_emg=t_emg, t=t, e=e, c1=c1, c2=c2, pos=pos)


def test_frame_history_is_eq1_at_the_emg_rate(rng):
    """u solved frame by frame equals Eq. 1 run at the EMG rate on recorded + held adjustment
    (superposition: the recorded part from rest at e(0), the adjustment from zero before the trial)."""
    problem, s = _synthetic_problem(rng)
    sol = cl.solve_frames(problem)
    delta = sol["x"] - problem.x_recorded                         # per frame, held over its EMG samples
    ratio = s["t_emg"].size // s["t"].size
    held = np.vstack([np.zeros((1, delta.shape[1])), np.repeat(delta, ratio, axis=0)])
    m = delta.shape[1]
    u = (act.twitch_response_at(s["e"], s["c1"], s["c2"], np.zeros(m), s["pos"])[0]
         + act.twitch_response_at(held, s["c1"], s["c2"], np.zeros(m), s["pos"] + 1, clip=False)[0])
    np.testing.assert_allclose(sol["u"], u, atol=1e-12)
    assert np.all(sol["x"] >= -1e-15) and np.all(sol["x"] <= 1 + 1e-15)


@pytest.mark.parametrize("weights", [(1.0, 0.5, 2.0), (1.0, 0.0, 0.0)], ids=["hybrid", "no-regularisation"])
def test_each_frame_is_at_least_as_good_as_scipy(rng, weights):
    """Same per-frame problem (same history) solved by scipy's L-BFGS-B from two starts."""
    problem, _ = _synthetic_problem(rng, w=weights)
    sol = cl.solve_frames(problem)
    worst = -np.inf
    for i in range(0, problem.target.shape[0], 6):
        c, g = sol["u_free"][i], sol["gain"][i]
        xr = problem.x_recorded[i, problem.free]
        lo, hi = problem.lower[i].copy(), problem.upper[i].copy()
        lo = np.minimum(np.maximum(lo, xr - c / g), problem.upper[i])   # u kept in [0, 1] at the frame
        hi = np.maximum(np.minimum(hi, xr + (1 - c) / g), lo)
        f = lambda z: cl.frame_objective(problem, i, z, c, g)  # noqa: E731
        ref = min(minimize(f, x0, bounds=list(zip(lo, hi)), method="L-BFGS-B",
                           options=dict(ftol=1e-15, gtol=1e-11, maxiter=20000)).fun
                  for x0 in (np.clip(xr, lo, hi), (lo + hi) / 2))
        worst = max(worst, (f(sol["x"][i]) - ref) / max(ref, 1.0))
    assert worst < 1e-6


def _minimal_with_mode(tmp_path, mode_xml):
    setup = write_minimal(tmp_path)
    text = setup.read_text().replace("<resultsDirectory>", mode_xml + "\n  <resultsDirectory>")
    setup.write_text(text)
    return setup


def test_mode_element_errors_are_collected(tmp_path):
    setup = _minimal_with_mode(tmp_path, """<mode type="hybrid">
    <momentWeight>-1</momentWeight>
    <predictedMTUs>flexr</predictedMTUs>
    <trackedMTUs>extensor</trackedMTUs>
    <excitationBounds lower="0.5" upper="0.2"/>
  </mode>""")
    with pytest.raises(SetupError) as e:
        read_run_setup(setup)
    msg = str(e.value)
    assert "momentWeight" in msg and "outside" in msg
    assert "predicted MTU 'flexr'" in msg and "flexor" in msg      # with the suggestion
    assert "lower=0.5 must be below upper=0.2" in msg
    setup.write_text(setup.read_text().replace('type="hybrid"', 'type="hybird"'))
    with pytest.raises(SetupError, match="hybird"):
        read_run_setup(setup)


def test_open_loop_mode_is_the_plain_run(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    plain = read_run_setup(write_minimal(tmp_path / "a"))
    ol = read_run_setup(_minimal_with_mode(tmp_path / "b", '<mode type="openLoop"/>'))
    assert ol.mode.kind == "openLoop"
    ra, rb = pipeline.run_trial(plain, plain.trials[0], plain.model), pipeline.run_trial(ol, ol.trials[0], ol.model)
    assert ra.arrays.keys() == rb.arrays.keys()
    for k in ra.arrays:
        np.testing.assert_array_equal(ra.arrays[k], rb.arrays[k])


def test_mode_without_moments_is_a_setup_error(tmp_path):
    setup = _minimal_with_mode(tmp_path, '<mode type="staticOptimisation"/>')
    setup.write_text(setup.read_text().replace('<jointMoments file="id.sto"/>', ""))
    r = CliRunner().invoke(cli, ["run", str(setup)])
    assert r.exit_code == 2 and "jointMoments" in r.output and "Traceback" not in r.output, r.output


def test_mode_run_writes_closed_loop_outputs(tmp_path):
    """emgAssisted on the tiny model (elastic tendon): outputs registered, tracking improved."""
    setup = _minimal_with_mode(tmp_path, """<mode type="emgAssisted">
    <momentWeight>1</momentWeight><trackingWeight>0.01</trackingWeight><excitationWeight>0.01</excitationWeight>
    <predictedMTUs>flexor</predictedMTUs>
  </mode>""")
    r = CliRunner().invoke(cli, ["run", str(setup)])
    assert r.exit_code == 0, r.output
    out = tmp_path / "out"
    for stem in ("closed_loop_excitations", "excitation_adjustments", "open_loop_activations", "open_loop_moments",
                 "tracking_errors", "objective_moment_terms", "objective_excitation_terms", "objective_tracking_terms"):
        assert (out / "t1" / f"{stem}.sto").is_file(), stem
    with h5py.File(out / "results.h5") as h5:
        g = h5["t1"]
        rec, cl_m, ol_m = g["recorded_moments"][:], g["joint_moments"][:], g["open_loop_moments"][:]
        assert g["closed_loop_excitation"].attrs["unit"] == "1"
        np.testing.assert_allclose(g["tracking_error"][:], cl_m - rec)
        np.testing.assert_allclose(g["objective_moment_terms"][:], (cl_m - rec) ** 2)
        role = g["closed_loop_role"][:]
        assert list(role) == [2, 1]                                  # flexor synthesised, extensor adjusted
    assert np.sqrt(np.mean((cl_m - rec) ** 2)) < 0.5 * np.sqrt(np.mean((ol_m - rec) ** 2))


@pytest.mark.requires_data
def test_read_ceinms_execution_as_it_is():
    path = shared_path("gait-ceinms-testdata", "config", "execution_hybrid.xml")
    spec, settings = read_ceinms_execution(path)
    assert spec.kind == "hybrid"
    # CEINMS' MinTorqueTrackEMGs: alpha on moments, beta on EMG tracking, gamma on excitations
    assert (spec.moment_weight, spec.tracking_weight, spec.excitation_weight) == (1.0, 2.0, 3.0)
    assert len(spec.tracked) == 32 and spec.predicted == ["psoas_r", "illiacus_r"]
    assert settings == {"tendon": "stiff", "activation": "exponential"}
    assert any("algorithm" in s for s in spec.ignored) and "elaboratedDoFs" in spec.ignored


def _r2(pred, rec):
    return metrics.r2(rec, pred)


@pytest.mark.requires_data
def test_ceinms_hybrid_tracks_moments_and_synthesises_psoas_iliacus():
    """CEINMS' test data, its calibrated subject and its hybrid execution file (as it is)."""
    shared_path("gait-ceinms-testdata")
    s = read_run_setup(REPO / "setups" / "ceinms_testdata_hybrid.xml")
    assert s.mode.kind == "hybrid" and s.mode.source.name == "execution_hybrid.xml"
    for trial in (s.trials[0], s.trials[2]):            # FastWalking, CrossOvers1
        res = pipeline.run_trial(s, trial, s.model)
        a = res.arrays
        for dof, m in res.metrics.items():               # closed loop beats open loop on every DOF
            assert m["r2"] > m["open_loop_r2"] + 0.1, (trial.name, dof, m)
            assert m["r2"] > 0.5, (trial.name, dof, m)
        assert np.abs(a["table_error"]).max() < 0.1      # tabulated vs full-model moments, N*m
        psoas = [res.mtu_names.index(n) for n in ("psoas_r", "illiacus_r")]
        assert np.all(a["excitation"][:, psoas] == 0)    # 'nil' in CEINMS' mapping
        assert a["closed_loop_excitation"][:, psoas].max() > 0.05
        assert 0.01 < np.sqrt(np.mean(a["excitation_adjustment"] ** 2)) < 0.5


@pytest.mark.requires_data
def test_static_optimisation_matches_scipy_on_ceinms_data():
    """Static optimisation (all 34 MTUs synthesised) vs scipy on the same per-frame problems."""
    shared_path("gait-ceinms-testdata")
    s = read_run_setup(REPO / "setups" / "ceinms_testdata_calibrated.xml")
    inputs = pipeline.load_trial(s, s.trials[0], s.model)
    ol = pipeline.simulate(inputs, s.model)
    out = cl.run_closed_loop(inputs, s.model, ModeSpec(kind="staticOptimisation", moment_weight=1.0,
                                                       excitation_weight=1.0), ol)
    pr, sol = out["_problem"], out["_solution"]
    assert pr.free.size == 34 and not pr.tracked.any()
    rel = []
    for i in range(0, inputs.time.size, 12):
        c, g = sol["u_free"][i], sol["gain"][i]
        xr = pr.x_recorded[i, pr.free]
        lo = np.minimum(np.maximum(pr.lower[i], xr - c / g), pr.upper[i])
        hi = np.maximum(np.minimum(pr.upper[i], xr + (1 - c) / g), lo)
        f = lambda z: cl.frame_objective(pr, i, z, c, g)  # noqa: E731
        ref = minimize(f, sol["x"][i], bounds=list(zip(lo, hi)), method="L-BFGS-B",
                       options=dict(ftol=1e-15, gtol=1e-11, maxiter=20000)).fun
        rel.append((f(sol["x"][i]) - ref) / max(ref, 1.0))
    assert max(rel) < 1e-6            # scipy started at our solution finds nothing better
    r2 = _r2(out["joint_moments"], inputs.recorded_moments)
    assert np.all(r2 > 0.75), r2


@pytest.mark.slow
@pytest.mark.requires_data
def test_walk45_withheld_channels_hybrid_and_synergies():
    """walk45, CEINMS-RT's calibrated subject: tib_ant_r and med_gas_r EMG removed, synthesised
    in hybrid mode (the other MTUs adjusted) and by synergy extrapolation; correlation with the
    withheld envelopes (frames whose delayed excitation lies inside the trial)."""
    shared_path("gait-ceinms-rt", "walk45")
    s = read_run_setup(REPO / "setups" / "gait_ceinms_rt_walk_ceinms_rt_calibrated.xml")
    model = s.model.subset(s.dofs)
    trial = [t for t in s.trials if t.name == "walk45"][0]
    withheld = ["tib_ant_r", "med_gas_r"]
    mapping = {**trial.excitations.mapping, **{w: [] for w in withheld}}
    held = dataclasses.replace(trial, excitations=dataclasses.replace(trial.excitations, mapping=mapping))
    full = pipeline.load_trial(s, trial, model)
    inputs = pipeline.load_trial(s, held, model)
    ol = pipeline.simulate(inputs, model)
    idx = [inputs.mtu_names.index(w) for w in withheld]
    truth = np.column_stack([np.interp(inputs.time, full.excitation_time, np.clip(full.excitation[:, j], 0, 1))
                             for j in idx])
    valid = inputs.time + model.parameter_array("em_delay").max() <= inputs.time[-1]
    others = [m for m in inputs.mtu_names if m not in withheld]
    r = {}
    for kind in ("hybrid", "synergyExtrapolation"):
        spec = ModeSpec(kind=kind, moment_weight=1, tracking_weight=2, excitation_weight=3, predicted=withheld,
                        tracked=others if kind == "hybrid" else None, synergies=4)
        out = cl.run_closed_loop(inputs, model, spec, ol)
        syn = out["closed_loop_excitation"][:, idx]
        r[kind] = [np.corrcoef(syn[valid, j], truth[valid, j])[0, 1] for j in range(2)]
        r2 = _r2(out["joint_moments"], inputs.recorded_moments)
        assert r2[1] > _r2(ol["joint_moments"], inputs.recorded_moments)[1]   # ankle tracked better
    # measured (README): hybrid r = 0.44 (tib_ant), 0.26 (med_gas); synergies 0.50, 0.83
    assert r["hybrid"][0] > 0.35 and r["hybrid"][1] > 0.15, r
    assert r["synergyExtrapolation"][0] > 0.4 and r["synergyExtrapolation"][1] > 0.7, r


def test_report_shows_recorded_vs_closed_loop_excitations(tmp_path):
    """The HTML report of a closed-loop run has the recorded vs adjusted/synthesised figure."""
    setup = _minimal_with_mode(tmp_path, """<mode type="emgAssisted">
    <momentWeight>1</momentWeight><trackingWeight>0.01</trackingWeight><excitationWeight>0.01</excitationWeight>
    <predictedMTUs>flexor</predictedMTUs>
  </mode>""")
    assert CliRunner().invoke(cli, ["run", str(setup)]).exit_code == 0
    r = CliRunner().invoke(cli, ["report", str(setup), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    page = next((tmp_path / "rep").glob("*.html")).read_text()
    assert 'id="out-t1-closed-loop"' in page or "out-t1-closed-loop" in page
    assert "flexor (synthesised)" not in page or "closed-loop excitations" in page
    assert "closed-loop excitations" in page


@pytest.mark.requires_data
def test_synergy_extrapolation_run_through_the_cli(tmp_path):
    """One CEINMS trial, psoas/iliacus from 4 synergies of the 16 channels, via `nmsctl run`."""
    shared_path("gait-ceinms-testdata")
    text = (REPO / "setups" / "ceinms_testdata_calibrated.xml").read_text()
    text = text.replace('../../shared/', f'{REPO.parent}/shared/')
    start, end = text.index('  <trial name="FastWalking1">'), text.index("</nmsctlRun>")
    text = text[:start] + text[end:]                       # FastWalking only
    text = text.replace("<tendon>", '<mode type="synergyExtrapolation"><excitationWeight>0</excitationWeight>'
                        "<predictedMTUs>psoas_r illiacus_r</predictedMTUs><synergies>4</synergies></mode>\n  <tendon>")
    setup = tmp_path / "syn.xml"
    setup.write_text(text)
    r = CliRunner().invoke(cli, ["run", str(setup), "-o", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    with h5py.File(tmp_path / "out" / "results.h5") as h5:
        g = h5["FastWalking"]
        assert h5.attrs["mode"] == "synergyExtrapolation"
        w = g["synergy_weights"][:]
        assert w.shape == (2, 4) and np.all(w >= 0) and w.sum() > 0
        assert g["synergy_vaf"][0] > 0.9
        names = list(g.attrs["mtu_names"])
        ex = g["closed_loop_excitation"][:]
        psoas = [names.index("psoas_r"), names.index("illiacus_r")]
        others = [j for j in range(len(names)) if j not in psoas]
        np.testing.assert_array_equal(ex[:, others], np.clip(g["excitation"][:, others], 0, 1))
        assert np.all(ex[:, psoas] >= 0)
        rec, cl_m, ol_m = g["recorded_moments"][:], g["joint_moments"][:], g["open_loop_moments"][:]
    hip = 1  # R_hip_fe: psoas and iliacus are hip flexors
    assert np.mean((cl_m[:, hip] - rec[:, hip]) ** 2) < np.mean((ol_m[:, hip] - rec[:, hip]) ** 2)
