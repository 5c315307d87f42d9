"""CEINMS 0.9 compatibility mode: the update scheme, its pieces, and agreement with the 0.9 binary."""
from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import REPO, shared_path
from minimal import write_minimal

from nmsctl import pipeline
from nmsctl.activation import twitch_response, twitch_response_ceinms09
from nmsctl.cli.main import cli
from nmsctl.errors import SetupError
from nmsctl.io.ceinms_outputs import read_ceinms_outputs
from nmsctl.mtu.dynamics import MTUParameters, solve_stiff
from nmsctl.mtu.fmm import fmm_coefficients
from nmsctl.setup.run_xml import read_run_setup

FS_EMG, FS_KIN = 2000.0, 250.0


def _timebases(n_frames=40, lead=12):
    """EMG at 2 kHz starting ``lead`` samples before the first of ``n_frames`` frames at 250 Hz."""
    step = int(FS_EMG / FS_KIN)
    te = np.arange(lead + step * n_frames) / FS_EMG
    tk = te[lead::step][:n_frames]
    return te, tk, lead, step


# --- the update scheme ----------------------------------------------------------------------

def test_samples_between_frames_are_skipped(rng):
    """After the first frame only the sample at each frame enters the filter."""
    te, tk, lead, step = _timebases()
    x = rng.uniform(0, 1, (te.size, 3))
    c1, c2 = np.array([-0.9, -0.5, -0.95]), np.array([-0.8, -0.4, -0.97])
    u = twitch_response_ceinms09(x, te, tk, c1, c2)[0]
    y = x.copy()
    between = np.setdiff1d(np.arange(lead, te.size), np.arange(lead, te.size, step))
    y[between] = rng.uniform(0, 1, (between.size, 3))
    np.testing.assert_array_equal(twitch_response_ceinms09(y, te, tk, c1, c2)[0], u)
    # ...whereas every sample before the first frame is filtered
    y = x.copy()
    y[lead - 1] += 0.1
    assert np.all(np.abs(twitch_response_ceinms09(y, te, tk, c1, c2)[0, 0] - u[0]) > 1e-4)


def test_is_eq1_on_the_decimated_sequence(rng):
    """The same recursion as Eq. 1, run on [samples before frame 1] + [sample at each frame]."""
    te, tk, lead, step = _timebases()
    x = rng.uniform(0, 1, (te.size, 2))
    c1, c2 = np.array([-0.7, -0.99]), np.array([-0.6, -0.98])
    u = twitch_response_ceinms09(x, te, tk, c1, c2)[0]
    seq = np.concatenate([x[:lead], x[lead::step][:tk.size]])
    # CEINMS' start-up rule at the third update: past responses = mean of the first two inputs.
    # From rest at that mean, Eq. 1 is the zero-state response to (seq - mean) plus the mean.
    mean = 0.5 * (seq[0] + seq[1])
    ref = twitch_response(seq[2:] - mean, c1, c2, 0.0, clip=False, initial="zero") + mean
    np.testing.assert_allclose(u, ref[lead - 2:], rtol=0, atol=1e-12)


def test_constant_excitation_is_steady_from_the_third_update():
    te, tk, _, _ = _timebases(lead=0)
    x = np.full((te.size, 2), 0.37)
    u = twitch_response_ceinms09(x, te, tk, [-0.9, -0.2], [-0.9, -0.3])[0]
    np.testing.assert_allclose(u[2:], 0.37, rtol=0, atol=1e-14)


def test_delay_shifts_the_samples_used(rng):
    te, tk, lead, step = _timebases(lead=40)
    x = rng.uniform(0, 1, (te.size, 1))
    d = 10 / FS_EMG
    u_d = twitch_response_ceinms09(x, te, tk, [-0.8], [-0.7], delay_s=d)[0]
    # a delay d is the undelayed scheme on the record started d earlier
    u_0 = twitch_response_ceinms09(x, te + d, tk, [-0.8], [-0.7])[0]
    np.testing.assert_array_equal(u_d, u_0)
    assert not np.allclose(u_d, twitch_response_ceinms09(x, te, tk, [-0.8], [-0.7])[0])


def test_parameter_sets_are_independent(rng):
    te, tk, _, _ = _timebases()
    x = rng.uniform(0, 1, (te.size, 2))
    c1 = np.array([[-0.9, -0.5], [-0.3, -0.99]])
    c2 = np.array([[-0.8, -0.5], [-0.2, -0.95]])
    both = twitch_response_ceinms09(x, te, tk, c1, c2)
    for s in range(2):
        np.testing.assert_array_equal(both[s], twitch_response_ceinms09(x, te, tk, c1[s], c2[s])[0])


@pytest.mark.parametrize("bad, match", [
    (dict(c1=[0.1]), "c1"), (dict(delay_s=-0.01), "delay_s"), (dict(frame_time=[0.1, 0.05]), "increasing")])
def test_rejects_bad_inputs(bad, match):
    te, tk, _, _ = _timebases()
    kw = dict(excitation=np.zeros((te.size, 1)), excitation_time=te, frame_time=tk, c1=[-0.5], c2=[-0.5])
    kw.update(bad)
    with pytest.raises(ValueError, match=match):
        twitch_response_ceinms09(**kw)


# --- fibre velocity as 0.9 computes it --------------------------------------------------------

def _stiff_case(rng, n=60, m=3):
    t = np.arange(n) / FS_KIN
    lmt = 0.3 + 0.02 * np.sin(2 * np.pi * 1.3 * t)[:, None] * np.array([1.0, -0.5, 2.0])
    a = rng.uniform(0, 1, (n, m))
    p = MTUParameters.from_arrays(optimal_fibre_length=np.array([0.1, 0.08, 0.12]),
                                  pennation_at_optimal=np.radians([10.0, 0.0, 20.0]),
                                  tendon_slack_length=np.array([0.2, 0.22, 0.18]),
                                  max_isometric_force=np.array([1000.0, 800.0, 1500.0]),
                                  damping=np.full(m, 0.1))
    return t, a, lmt, p


def test_fmm_velocity_and_l0_normalisation(rng):
    t, a, lmt, p = _stiff_case(rng)
    ref = solve_stiff(t, a, lmt, p)
    c09 = solve_stiff(t, a, lmt, p, velocity_spline="fmm", velocity_normalisation="l0")
    np.testing.assert_array_equal(c09.fibre_length, ref.fibre_length)
    for j in range(3):
        np.testing.assert_allclose(c09.fibre_velocity[:, j], fmm_coefficients(t, c09.fibre_length[:, j])[0],
                                   rtol=1e-9, atol=1e-12)
    # the two splines differ only near the ends
    np.testing.assert_allclose(c09.fibre_velocity[6:-6], ref.fibre_velocity[6:-6], rtol=1e-3, atol=1e-6)
    vmax = np.asarray(p.max_contraction_velocity)
    l0 = np.asarray(p.optimal_fibre_length)
    np.testing.assert_allclose(c09.norm_fibre_velocity, np.clip(c09.fibre_velocity / (l0 * vmax), -1, 1),
                               rtol=1e-12, atol=1e-15)
    l0a = l0 * (np.asarray(p.percentage_change) * (1 - a) + 1)
    np.testing.assert_allclose(ref.norm_fibre_velocity, np.clip(ref.fibre_velocity / (l0a * vmax), -1, 1),
                               rtol=1e-12, atol=1e-15)


def test_velocity_options_are_checked(rng):
    t, a, lmt, p = _stiff_case(rng)
    with pytest.raises(ValueError, match="velocity_spline"):
        solve_stiff(t, a, lmt, p, velocity_spline="natural")
    with pytest.raises(ValueError, match="velocity_normalisation"):
        solve_stiff(t, a, lmt, p, velocity_normalisation="l0(a)")


# --- setup element ----------------------------------------------------------------------------

def test_setup_element(tmp_path):
    run = write_minimal(tmp_path)
    assert read_run_setup(run).compatibility is None
    text = run.read_text()
    run.write_text(text.replace("<tendon>elastic</tendon>", "<tendon>elastic</tendon>\n  <compatibility>ceinms09</compatibility>"))
    with pytest.raises(SetupError, match="stiff tendon only"):
        read_run_setup(run)
    run.write_text(text.replace("<tendon>elastic</tendon>", "<tendon>stiff</tendon><compatibility>ceinms09</compatibility>"))
    assert read_run_setup(run).compatibility == "ceinms09"
    run.write_text(text.replace("<tendon>elastic</tendon>", "<compatibility>ceinms08</compatibility>"))
    with pytest.raises(SetupError, match="ceinms08"):
        read_run_setup(run)


def test_cli_runs_the_mode(tmp_path):
    run = write_minimal(tmp_path)
    run.write_text(run.read_text().replace("<tendon>elastic</tendon>",
                                           "<tendon>stiff</tendon><compatibility>ceinms09</compatibility>"))
    r = CliRunner().invoke(cli, ["run", str(run), "-o", str(tmp_path / "out")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "out").is_dir()


# --- agreement with the CEINMS 0.9 binary -------------------------------------------------------

SETUPS = {"uncal": "ceinms09_testdata_uncalibrated.xml", "ref2015": "ceinms09_testdata.xml",
          "cal": "ceinms09_testdata_cal09.xml"}
TRIALS = ["FastWalking", "FastWalking1", "CrossOvers1", "Running1", "SideStep1"]


@pytest.mark.requires_data
@pytest.mark.parametrize("subject", list(SETUPS))
def test_agrees_with_ceinms09_binary(subject):
    """Every frame of every trial against CEINMS 0.9's own outputs (written with 6 significant digits).

    Target of issue 9: |Δa| <= 0.01 and |ΔM| <= 1 % of the moment's range. Measured (all 15 runs):
    |Δa| <= 5.0e-7 and |ΔM|/range <= 4.6e-6, i.e. the rounding of 0.9's output files; pinned at
    2e-6 and 2e-5.
    """
    ref_dir = shared_path("ceinms09-reference", f"out_{subject}")
    setup = read_run_setup(REPO / "setups" / SETUPS[subject])
    assert setup.compatibility == "ceinms09" and setup.tendon == "stiff"
    assert [t.name for t in setup.trials] == TRIALS
    table = {}
    for trial in setup.trials:
        res = pipeline.run_trial(setup, trial, setup.model)
        ref = read_ceinms_outputs(ref_dir / trial.name, res.mtu_names, res.dof_names)
        np.testing.assert_allclose(res.time, ref["time"], rtol=0, atol=1e-9)
        da = np.abs(res.arrays["activation"] - ref["activation"]).max()
        dm = np.abs(res.arrays["joint_moments"] - ref["joint_moments"]).max(0) / np.ptp(ref["joint_moments"], 0)
        dl = np.abs(res.arrays["norm_fibre_length"] - ref["norm_fibre_length"]).max()
        df = np.abs(res.arrays["force"] - ref["force"]) / (1 + np.abs(ref["force"]))
        table[trial.name] = (da, dm)
        assert da <= 2e-6, (trial.name, da)
        assert np.all(dm <= 2e-5), (trial.name, dict(zip(res.dof_names, dm)))
        assert dl <= 1e-5 and df.max() <= 1e-5, (trial.name, dl, df.max())
    # the default (EMG-rate filter, l0(a) velocity normalisation) is a different model: it must
    # not pass these bounds, or the comparison above would not discriminate
    setup.compatibility = None
    res = pipeline.run_trial(setup, setup.trials[0], setup.model)
    ref = read_ceinms_outputs(ref_dir / TRIALS[0], res.mtu_names, res.dof_names)
    assert np.abs(res.arrays["activation"] - ref["activation"]).max() > 0.01
