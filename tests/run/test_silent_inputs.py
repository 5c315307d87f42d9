"""Kind 5 of issue 8: inputs that used to give silently wrong results (exit 0).

Each case writes one bad file into the minimal set-up and asserts the exact outcome: exit 2 with
the file (and line/column) named and the fix, or exit 0 with one warning line giving the count.
"""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from badinput import (
    T_EMG,
    T_KIN,
    edit,
    error_text,
    invoke,
    setup_in,
    warning_lines,
    write_emg,
    write_id,
    write_ik,
)
from cases import CAL_SILENT as CAL
from minimal import _sto

from nmsctl.errors import DataFileError
from nmsctl.io.emg import read_emg, write_emg_hdf5


def _flex_with(values_at, value):
    x = 0.2 + 0.2 * np.sin(2 * np.pi * T_EMG) ** 2
    x[values_at] = value
    return x


def _gap(t, a, b):
    return np.concatenate([t[:a], t[b:]])


# (id, edit of the folder, needles of the one error line). The minimal trial uses 0.1-0.9 s.
ERRORS = [
    # ID moments not covering the trial window (were held constant: R2 of -158 or worse)
    ("id-ends-early", lambda d: write_id(d, np.arange(0, 0.5, 0.01)),
     ["id.sto", "cover 0-0.49 s but the trial uses 0.1-0.9 s"]),
    ("id-starts-late", lambda d: write_id(d, np.arange(0.3, 1.0 + 1e-9, 0.01)),
     ["id.sto", "cover 0.3-1 s but the trial uses 0.1-0.9 s"]),
    ("id-inside-window", lambda d: write_id(d, np.arange(0.2, 0.8, 0.01)),
     ["id.sto", "cover 0.2-0.", "but the trial uses 0.1-0.9 s", "<timeRange start=... end=...> within 0.2-0."]),
    # excitations above 1 (an envelope in percent, or not normalised) were clipped silently
    ("envelope-in-percent", lambda d: write_emg(d, ext=100 * (0.1 + 0.3 * np.cos(2 * np.pi * T_EMG) ** 2)),
     ["emg.sto:", "column 'ext'", "1001 of 1001 samples are above 1", "looks like percent: divide by 100"]),
    ("envelope-not-normalised", lambda d: write_emg(d, ext=3 * np.cos(2 * np.pi * T_EMG) ** 2),
     ["column 'ext'", "samples are above 1 (max 3 in row 1)"]),
    ("envelope-one-1e300", lambda d: write_emg(d, ext=np.where(np.arange(T_EMG.size) == 500, 1e300, 0.2)),
     ["emg.sto:508", "column 'ext'", "1 of 1001 samples are above 1 (max 1e+300 in row 501)"]),
    # EMG time base
    ("emg-time-in-ms", lambda d: write_emg(d, T_EMG * 1000),
     ["emg.sto:7", "column 'time'", "(1 Hz)", "looks like milliseconds", "divide it by 1000"]),
    ("emg-10-hz", lambda d: write_emg(d, np.arange(0, 1.0 + 1e-9, 0.1)),
     ["emg.sto:7", "sampled every 0.1 s (10 Hz), outside the plausible 50-200000 Hz"]),
    ("emg-25-hz", lambda d: write_emg(d, np.arange(0, 1.0 + 1e-9, 0.04)),
     ["(25 Hz), outside the plausible 50-200000 Hz"]),
    ("emg-gap", lambda d: write_emg(d, _gap(T_EMG, 300, 600)),
     ["emg.sto:308", "time jumps from 0.299 to 0.6 s", "1 such gap(s)"]),
    ("emg-two-gaps", lambda d: write_emg(d, _gap(_gap(T_EMG, 700, 720), 200, 260)),
     ["emg.sto:208", "time jumps from 0.199 to 0.26 s", "2 such gap(s)"]),
    ("emg-variable-rate", lambda d: write_emg(d, np.cumsum(np.where(np.arange(T_EMG.size) < 500, 0.001, 0.0015)) - 0.001),
     ["emg.sto:", "column 'time'", "EMG envelope time stamps are not uniform", "resample the file to a constant rate"]),
    ("ik-drifting-clock", lambda d: write_ik(d, T_KIN * (1 + 0.5 * T_KIN)),
     ["ik.mot:", "joint-angle time stamps are not uniform"]),
    ("emg-raw-too-slow", lambda d: (write_emg(d, np.arange(0, 1.0 + 1e-9, 0.005)),
                                    edit(d / "run.xml", 'type="envelope"', 'type="raw"')),
     ["emg.sto:7", "raw EMG sampled every 0.005 s (200 Hz), outside the plausible 500-200000 Hz"]),
    ("ik-gap", lambda d: write_ik(d, _gap(T_KIN, 40, 60)),
     ["ik.mot:48", "joint-angle time jumps from 0.39 to 0.6 s"]),
    ("ik-time-in-ms", lambda d: write_ik(d, np.arange(0, 100_000 + 1e-6, 1000.0)),
     ["ik.mot:7", "joint-angle sampled every 1000 s"]),
    ("id-gap", lambda d: write_id(d, _gap(T_KIN, 50, 70)),
     ["id.sto:58", "joint-moment time jumps from 0.49 to 0.7 s"]),
    # joint angles in the wrong unit
    ("ik-degrees-flagged-radians", lambda d: write_ik(d, in_degrees=False),
     ["ik.mot:", "column 'knee'", "read as radians (inDegrees=no in its header) is beyond +-180 degrees",
      "set inDegrees=yes"]),
    ("ik-degrees-no-header-flag", lambda d: write_ik(d, in_degrees=False, header=False),
     ["column 'knee'", "read as radians (no inDegrees in its header)", "unit=\"deg\""]),
    ("ik-degrees-setup-says-rad", lambda d: edit(d / "run.xml", '<jointAngles file="ik.mot"/>',
                                                 '<jointAngles file="ik.mot" unit="rad"/>'),
     ["column 'knee'", "read as radians (unit in run.xml)"]),
    ("ik-radians-flagged-degrees", lambda d: write_ik(d, knee_deg=0.6 + 0.4 * np.sin(2 * np.pi * T_KIN)),
     ["ik.mot:7", "read as degrees (inDegrees=yes in its header) all lie within +-3.14 degrees",
      "they look like radians", "inDegrees=no"]),
    # NaN settings that were ignored
    ("lowpass-nan-envelope", lambda d: edit(d / "run.xml", 'type="envelope"', 'type="envelope" lowPass="NaN"'),
     ["run.xml:8", "lowPass is 'NaN'; give a finite number", "applies to type=\"raw\" only"]),
    ("lowpass-nan-raw", lambda d: edit(d / "run.xml", 'type="envelope"', 'type="raw" lowPass="NaN"'),
     ["run.xml:8: <excitations>: lowPass is 'NaN'; give a finite number"]),
    ("curve-parameter-nan", lambda d: edit(d / "model.xml", "<damping>0.1</damping>",
                                           "<damping>0.1</damping><curveSet>thelen2003</curveSet>"
                                           "<curveParameters><Af>NaN</Af></curveParameters>"),
     ["model.xml:5: <Af>: value is 'NaN'; give a finite number"]),
    ("spline-coefficient-nan", lambda d: edit(d / "model.xml", '<mtu name="flexor">0.3525 ', '<mtu name="flexor">NaN '),
     ["model.xml:", "<mtu>: 1 of 5 values are not finite (first: value 1, 'NaN')"]),
    ("spline-coefficient-inf", lambda d: edit(d / "model.xml", '<mtu name="extensor">0.21999999999999997 ', '<mtu name="extensor">-INF '),
     ["1 of 5 values are not finite (first: value 1, '-INF')"]),
    ("curve-point-nan", lambda d: edit(d / "model.xml", "<damping>0.1</damping>",
                                       '<damping>0.1</damping><curve name="passiveForceLength"><x>1 1.5 NaN</x>'
                                       "<y>0 0.5 1</y></curve>"),
     ["<x>: 1 of 3 values are not finite (first: value 3, 'NaN')"]),
    # one corrupt raw-EMG sample would rescale the whole channel through max-normalisation
    ("raw-emg-1e300-sample", lambda d: (
        write_emg(d, flexor=np.random.default_rng(1).normal(size=T_EMG.size),
                  ext=np.where(np.arange(T_EMG.size) == 400, 1e300, np.random.default_rng(2).normal(size=T_EMG.size))),
        edit(d / "run.xml", 'type="envelope"', 'type="raw" bandLow="20" bandHigh="400"')),
     ["emg.sto:408", "column 'ext'", "1 raw EMG sample(s) more than 100 times the channel's normal range",
      "the largest, 1e+300 in row 401"]),
]


@pytest.mark.parametrize("mutate, needles", [c[1:] for c in ERRORS], ids=[c[0] for c in ERRORS])
@pytest.mark.parametrize("check", [False, True], ids=["run", "check"])
def test_silent_wrong_result_is_now_an_error(tmp_path, mutate, needles, check):
    run_xml = setup_in(tmp_path)
    mutate(tmp_path)
    code, out = invoke("run", run_xml, *(["--check"] if check else []))
    error_text(code, out, *needles)
    assert not (tmp_path / "out").exists()


WARNINGS = [
    ("envelope-slightly-above-1", lambda d: write_emg(d, ext=np.where(np.arange(T_EMG.size) % 20 == 0, 1.2, 0.3)),
     "emg.sto: column 'ext': 51 of 1001 samples above 1 (max 1.2 at 0 s); clipped to 1"),
    ("envelope-ringing-below-0", lambda d: write_emg(d, ext=np.where(np.arange(T_EMG.size) < 30, -0.05, 0.3)),
     "emg.sto: column 'ext': 30 of 1001 samples below -0.01 (min -0.05 at 0 s); clipped to 0"),
]


@pytest.mark.parametrize("mutate, line", [c[1:] for c in WARNINGS], ids=[c[0] for c in WARNINGS])
def test_clipped_excitations_are_counted_in_one_warning(tmp_path, mutate, line):
    run_xml = setup_in(tmp_path)
    mutate(tmp_path)
    code, out = invoke("run", run_xml)
    assert code == 0, out
    assert [w for w in warning_lines(out) if "clipped to" in w and "B-spline" not in w] == [f"warning: t1: {line}"]
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert f"t1: {line}" in metrics["trials"]["t1"]["warnings"]


def test_explicit_degrees_for_small_angles_is_trusted(tmp_path):
    """unit="deg" in the setup is the user's word: small angles run, but not unwarned (issue 21:
    a file in radians declared as degrees ran silently; tests/run/test_run_faults.py)."""
    run_xml = setup_in(tmp_path)
    write_ik(tmp_path, knee_deg=0.6 + 0.4 * np.sin(2 * np.pi * T_KIN))
    edit(run_xml, '<jointAngles file="ik.mot"/>', '<jointAngles file="ik.mot" unit="deg"/>')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out
    assert [w for w in warning_lines(out) if "they look like radians" in w]


# ---- HD-EMG files: grid codes and layouts ------------------------------------------------

def _h5(path, n_ch, **attrs):
    emg = np.random.default_rng(0).normal(size=(4096, n_ch))
    write_emg_hdf5(path, emg, 2048.0)
    with h5py.File(path, "a") as f:
        for k, v in attrs.items():
            f["emg"].attrs[k] = v
    return path


@pytest.mark.parametrize("n_ch, attrs, needles", [
    (64, {"grid_code": "GR99MM9999"}, ["attribute grid_code", "unknown grid_code 'GR99MM9999'", "add a grid_layout"]),
    (64, {"grid_code": "gr08mm13O5"}, ["unknown grid_code 'gr08mm13O5'"]),
    (32, {"grid_code": "GR08MM1305"}, ["grid GR08MM1305 has 64 electrodes but /emg has 32 channels"]),
    (32, {"grid_layout": np.arange(64).reshape(8, 8)}, ["grid_layout must be a rows x columns array of channel "
                                                         "indices 0..31"]),
    (32, {"grid_layout": np.arange(16).reshape(4, 4)}, ["grid_layout places 16 electrodes but /emg has 32 channels"]),
    (4, {"grid_layout": np.array([[0, 1], [1, 3]])}, ["grid_layout lists a channel twice"]),
    (4, {"grid_layout": np.array([[0, 1], [2, 3]]), "ied_mm": np.nan}, ["ied_mm = nan must be a positive distance"]),
], ids=["unknown-code", "code-typo", "code-64-for-32", "layout-64-for-32", "layout-16-for-32", "layout-duplicate",
        "ied-nan"])
def test_grid_geometry_must_match_the_channels(tmp_path, n_ch, attrs, needles):
    path = _h5(tmp_path / "rec.h5", n_ch, **attrs)
    with pytest.raises(DataFileError) as e:
        read_emg(path)
    for n in needles:
        assert n in str(e.value)
    assert str(e.value).startswith(str(path))


def test_known_grid_code_with_matching_channels_reads(tmp_path):
    rec = read_emg(_h5(tmp_path / "rec.h5", 64, grid_code="GR08MM1305"))
    assert rec.grid.code == "GR08MM1305" and int((rec.grid.layout >= 0).sum()) == 64


# ---- CSV: a first row of numbers with a typo is not a header ------------------------------

@pytest.mark.parametrize("first, needles", [
    ("0.1,0.25,abc", ["rec.csv:1", "column 3", "mixes numbers ('0.1', ...) with 'abc'"]),
    ("0.000,1.5e-3,O.2", ["rec.csv:1", "column 3", "with 'O.2'"]),
    ("x,0.5,0.7", ["rec.csv:1", "column 1", "with 'x'"]),
], ids=["typo-last", "letter-O-for-zero", "typo-first"])
def test_csv_first_row_with_a_typo_is_an_error(tmp_path, first, needles):
    p = tmp_path / "rec.csv"
    p.write_text(first + "\n" + "\n".join(f"{i / 2048:.6f},0.1,0.2" for i in range(1, 300)) + "\n")
    with pytest.raises(DataFileError) as e:
        read_emg(p, fs=2048)
    for n in needles:
        assert n in str(e.value)


def test_csv_header_of_channel_numbers_is_still_a_header(tmp_path):
    p = tmp_path / "rec.csv"
    p.write_text("time,1,2\n" + "\n".join(f"{i / 2048!r},0.1,0.2" for i in range(300)) + "\n")
    rec = read_emg(p)
    assert rec.channel_names == ["1", "2"] and rec.n_samples == 300


# ---- calibration: maxEvaluations bounds the evaluations made -------------------------------


@pytest.mark.parametrize("optimizer, bound", [
    ('<leastSquares starts="3" maxEvaluations="60" polishEvaluations="0"/>', 60),
    ('<leastSquares starts="1" maxEvaluations="25" polishEvaluations="0"/>', 25),
    ('<leastSquares starts="3" maxEvaluations="60" polishEvaluations="40"/>', 100),
], ids=["multistart", "single-start", "with-polish"])
def test_max_evaluations_bounds_the_evaluations_made(tmp_path, optimizer, bound):
    setup_in(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL.format(optimizer=optimizer))
    code, out = invoke("calibrate", tmp_path / "cal.xml")
    assert code == 0, out
    step = json.loads((tmp_path / "cal" / "calibration.json").read_text())["steps"][0]
    assert step["n_evaluations"] <= bound
    assert f"in {step['n_evaluations']} evaluations" in out


def test_least_squares_budget_is_exact_on_a_counting_problem():
    """Against a problem that only counts: the multistart never evaluates past its budget."""
    from nmsctl.calibration.optimizers import least_squares_multistart

    class Counting:
        n_evaluations = 0

        def residuals(self, z):
            self.n_evaluations += z.shape[0]
            return np.column_stack([z - 0.3, np.sin(7 * z).sum(axis=1, keepdims=True)])

    for budget in (7, 50, 600):
        p = Counting()
        found = least_squares_multistart(p, np.full(6, 0.9), starts=3, max_evaluations=budget)
        assert p.n_evaluations <= budget and found.n_evaluations == p.n_evaluations
        assert np.all((found.z >= 0) & (found.z <= 1))


def test_decompose_refuses_an_unknown_grid_code_with_exit_2(tmp_path):
    path = _h5(tmp_path / "rec.h5", 64, grid_code="GR99MM9999")
    code, out = invoke("decompose", "--emg", path, "-o", tmp_path / "o", "--check")
    error_text(code, out, "rec.h5: '/emg' attribute grid_code: unknown grid_code 'GR99MM9999'")
    assert not (tmp_path / "o").exists()


def test_envelope_in_volts_gives_one_warning(tmp_path):
    run_xml = setup_in(tmp_path)
    write_emg(tmp_path, ext=3e-4 * np.cos(2 * np.pi * T_EMG) ** 2)
    code, out = invoke("run", run_xml)
    assert code == 0, out
    assert [w for w in warning_lines(out) if "normalised" in w] == [
        "warning: t1: emg.sto: column 'ext': maximum 0.0003 over the whole file: the envelope does not look "
        "normalised (volts?); excitations this small give almost no force"]


def _lengths_and_arms(d, arm_scale=1.0):
    t = np.arange(0, 1.0 + 1e-9, 0.01)
    _sto(d / "lmt.sto", "lmt", ["flexor", "extensor"], t, np.column_stack([0.3 + 0 * t, 0.3 + 0.01 * t]))
    _sto(d / "ma.sto", "ma", ["flexor", "extensor"], t, np.column_stack([0.03 + 0 * t, -0.04 + 0 * t]) * arm_scale)
    edit(d / "run.xml", '<jointAngles file="ik.mot"/>', '<mtuLengths file="lmt.sto"/><momentArms dof="knee" file="ma.sto"/>')


def test_moment_arms_in_millimetres_are_an_error(tmp_path):
    run_xml = setup_in(tmp_path)
    _lengths_and_arms(tmp_path, 1000.0)
    error_text(*invoke("run", run_xml, "--check"), "ma.sto:8: column 'flexor': moment arm 30 m in row 1 is beyond 0.5 m "
               "(101 such rows): moment arms are in metres", "ma.sto:8: column 'extensor': moment arm -40 m")


def test_moment_arms_in_metres_pass(tmp_path):
    run_xml = setup_in(tmp_path)
    _lengths_and_arms(tmp_path)
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out


def test_spline_moment_arms_beyond_half_a_metre_are_an_error(tmp_path):
    run_xml = setup_in(tmp_path)
    text = (tmp_path / "model.xml").read_text()
    start = text.index('<mtu name="flexor">0')
    end = text.index("</mtu>", start)
    knots = -0.5 + 1.25 * np.arange(-1, 4)
    coefs = " ".join(repr(float(v)) for v in 3.0 - 1.0 * knots)  # 1 m of length per radian
    (tmp_path / "model.xml").write_text(text[:start] + '<mtu name="flexor">' + coefs + text[end:])
    error_text(*invoke("run", run_xml, "--check"), "model.xml:33: <mtu name='flexor'>: its B-spline gives moment arms "
               "beyond 0.5 m on 101 frames of trial 't1' (largest 1 m)")


def test_excitations_shorter_than_the_kinematics_give_one_warning(tmp_path):
    """Without <timeRange> the trial is the kinematics; an EMG file that ends half-way used to
    halve the simulated trial without a word."""
    run_xml = setup_in(tmp_path)
    edit(run_xml, '<timeRange start="0.1" end="0.9"/>', "")
    write_emg(tmp_path, time=np.arange(0, 0.5 + 1e-9, 0.001))
    code, out = invoke("run", run_xml)
    assert code == 0, out
    line = ("t1: the excitations in emg.sto cover 0-0.5 s but the kinematics 0-1 s; 50 of 101 kinematic frames "
            "outside the excitations are not simulated (give <timeRange> to choose the window)")
    assert [w for w in warning_lines(out) if "kinematic frames" in w] == [f"warning: {line}"]
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert line in metrics["trials"]["t1"]["warnings"]
    assert metrics["trials"]["t1"]["n_frames"] == 51


def test_excitations_covering_the_kinematics_give_no_coverage_warning(tmp_path):
    run_xml = setup_in(tmp_path)
    edit(run_xml, '<timeRange start="0.1" end="0.9"/>', "")
    code, out = invoke("run", run_xml)
    assert code == 0, out
    assert not [w for w in warning_lines(out) if "kinematic frames" in w]


def test_check_prints_the_input_warnings_of_the_run(tmp_path):
    """``run --check`` said OK and nothing else where ``run`` warns about the same inputs."""
    run_xml = setup_in(tmp_path)
    write_emg(tmp_path, ext=np.where(np.arange(T_EMG.size) % 20 == 0, 1.2, 0.3))
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out
    assert warning_lines(out) == ["warning: t1: emg.sto: column 'ext': 51 of 1001 samples above 1 (max 1.2 at 0 s); clipped to 1"]
    assert "OK (1 trials" in out
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("attrs, needle", [
    ('min="-30" max="120"', "model.xml:34: <grid>: DOF 'knee': the grid -30 to 120 rad goes beyond a full turn"),
    ('min="-30" max="120" unit="rad"', "the grid -30 to 120 rad goes beyond a full turn"),
    ('min="-500" max="120" unit="deg"', "the grid -500 to 120 degrees goes beyond a full turn"),
])
def test_spline_grid_in_degrees_declared_radians_is_an_error(tmp_path, attrs, needle):
    """A grid in degrees without unit="deg" used to be read as radians silently."""
    run_xml = setup_in(tmp_path)
    edit(tmp_path / "model.xml", 'min="-0.5" max="2.0"', attrs)
    error_text(*invoke("run", run_xml, "--check"), needle, 'add unit="deg" if these are degrees')


def test_spline_grid_in_degrees_declared_as_degrees_is_fine(tmp_path):
    run_xml = setup_in(tmp_path)
    edit(tmp_path / "model.xml", 'min="-0.5" max="2.0"', 'min="-28.6479" max="114.5916" unit="deg"')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out


def test_two_candidate_moment_columns_are_an_error(tmp_path):
    """A moment file with the angle 'knee' beside 'knee_moment' used the angle as the moment."""
    run_xml = setup_in(tmp_path)
    _sto(tmp_path / "id.sto", "id", ["knee", "knee_moment"], T_KIN,
         np.column_stack([np.degrees(0.6 + 0.4 * np.sin(2 * np.pi * T_KIN)), 10 * np.sin(2 * np.pi * T_KIN)]))
    error_text(*invoke("run", run_xml, "--check"), "id.sto:7: column 'knee': 2 columns could be the joint moment of "
               "'knee' ('knee', 'knee_moment')", '<dof name="knee" column="..."/> inside <jointMoments>')
    edit(run_xml, '<jointMoments file="id.sto"/>',
         '<jointMoments file="id.sto"><dof name="knee" column="knee_moment"/></jointMoments>')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out


def test_mapping_weights_above_one_count_the_clipped_excitation(tmp_path):
    """Weights summing to 3 lifted the excitation above 1, where it was clipped without a word."""
    run_xml = setup_in(tmp_path)
    edit(run_xml, '<channel weight="1">ext</channel>', '<channel weight="3">ext</channel>')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out
    lines = [w for w in warning_lines(out) if "weights sum" in w]
    assert len(lines) == 1 and lines[0].startswith("warning: t1: MTU 'extensor': its channel weights sum to 3 "
                                                   "(mapping in run.xml line 8), so its excitation exceeds 1 on ")
    assert "; clipped to 1" in lines[0]
    edit(run_xml, '<channel weight="3">ext</channel>', '<channel weight="1.5">ext</channel>')  # 0.4 x 1.5 < 1
    code, out = invoke("run", run_xml, "--check")
    assert code == 0 and not [w for w in warning_lines(out) if "weights sum" in w], out


def test_envelopes_each_normalised_to_their_own_maximum_give_one_warning(tmp_path):
    """Every channel peaking at exactly 1 means each was normalised to its own maximum in this
    recording (OpenSim's Rajagopal walk is such a file): an uncalibrated model then puts every muscle
    at full activation at its peak. A loud warning, not an error (calibration absorbs the scale)."""
    from nmsctl.check import check_unit_interval
    from nmsctl.io.sto import read_table

    t = np.arange(0, 1.0 + 1e-9, 0.001)
    shapes = np.column_stack([np.sin(np.pi * t) ** 2, np.cos(np.pi * t) ** 2, t])  # each peaks at 1
    _sto(tmp_path / "own.sto", "emg", ["a", "b", "c"], t, shapes)
    table = read_table(tmp_path / "own.sto")
    issues, warnings = check_unit_interval(table, [0, 1, 2], "EMG envelopes")
    assert issues == [] and len(warnings) == 1
    assert warnings[0].startswith("own.sto: all 3 channels used peak at exactly 1: each envelope looks normalised "
                                  "to its own maximum in this recording")
    # two channels, or one channel below its own maximum, say nothing: a session maximum can be 1 somewhere
    assert check_unit_interval(table, [0, 1], "EMG envelopes") == ([], [])
    _sto(tmp_path / "session.sto", "emg", ["a", "b", "c"], t, shapes * [1.0, 0.97, 1.0])
    assert check_unit_interval(read_table(tmp_path / "session.sto"), [0, 1, 2], "EMG envelopes") == ([], [])


def test_envelopes_clipped_at_one_are_not_called_normalised_to_their_own_maximum(tmp_path):
    """MVC-normalised envelopes of a sprint exceed 1 in every muscle and are often exported clipped
    at 1: they sit at 1 for a stretch, where an envelope divided by its own maximum touches 1 at
    one sample (or a few, from rounding). A plateau at 1 is not the own-maximum warning."""
    from nmsctl.check import check_unit_interval
    from nmsctl.io.sto import read_table

    t = np.arange(0, 1.0 + 1e-9, 0.001)
    bumps = np.column_stack([1.3 * np.sin(np.pi * t) ** 2, 1.2 * np.sin(np.pi * t) ** 4, 1.1 * t])
    _sto(tmp_path / "clipped.sto", "emg", ["a", "b", "c"], t, np.minimum(bumps, 1.0))
    issues, warnings = check_unit_interval(read_table(tmp_path / "clipped.sto"), [0, 1, 2], "EMG envelopes")
    assert issues == [] and not [w for w in warnings if "own maximum" in w], warnings
    # the same shapes each divided by their own maximum, written with 4 decimals: still the warning
    own = np.round(bumps / bumps.max(axis=0), 4)
    _sto(tmp_path / "own4.sto", "emg", ["a", "b", "c"], t, own)
    _, warnings = check_unit_interval(read_table(tmp_path / "own4.sto"), [0, 1, 2], "EMG envelopes")
    assert [w for w in warnings if "own maximum" in w], warnings
