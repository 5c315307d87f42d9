"""Kind 6 of issue 8: input problems that used to be reported as internal errors (exit 1).

Every case must now be exit 2 with one line naming the file:line and element (or the option)
and saying how to fix it; ``--check`` must find it too, and nothing may be written.
"""
from __future__ import annotations

import numpy as np
import pytest
from badinput import (
    T_EMG,
    edit,
    error_text,
    invoke,
    setup_in,
    write_emg,
    write_id,
    write_ik,
)
from minimal import _sto


def run_edit(old, new):
    return lambda d: edit(d / "run.xml", old, new)


MODEL_VALUES = [
    ("c1-nan", "<c1>-0.5</c1>", "<c1>NaN</c1>", "model.xml:9: <c1>: value is 'NaN'; give a finite number"),
    ("c2-inf", "<c2>-0.4</c2>", "<c2>INF</c2>", "model.xml:10: <c2>: value is 'INF'; give a finite number"),
    ("l0-nan", "<optimalFibreLength>0.1<", "<optimalFibreLength>NaN<", "<optimalFibreLength>: value is 'NaN'"),
    ("l0-in-mm", "<optimalFibreLength>0.1<", "<optimalFibreLength>100<",
     "optimalFibreLength = 100 is outside its admissible range (0, 1] m"),
    ("lts-1e300", "<tendonSlackLength>0.2<", "<tendonSlackLength>1e300<",
     "tendonSlackLength = 1e+300 is outside its admissible range (0, 2] m"),
    ("fmax-1e300", "<maxIsometricForce>1000<", "<maxIsometricForce>1e300<",
     "model.xml:8: <mtu name='flexor'>: maxIsometricForce = 1e+300 is outside its admissible range (0, 100000] N"),
    ("fmax-nan", "<maxIsometricForce>1000<", "<maxIsometricForce>NaN<", "<maxIsometricForce>: value is 'NaN'"),
    ("fmax-negative-inf", "<maxIsometricForce>1000<", "<maxIsometricForce>-INF<",
     "<maxIsometricForce>: value is '-INF'"),
    ("strength-inf", "<strengthCoefficient>1<", "<strengthCoefficient>INF<", "<strengthCoefficient>: value is 'INF'"),
    ("strength-1e300", "<strengthCoefficient>1<", "<strengthCoefficient>1e300<",
     "strengthCoefficient = 1e+300 is outside its admissible range (0, 100]"),
    ("pennation-nan", '<pennationAngle unit="deg">10<', '<pennationAngle unit="deg">NaN<',
     "<pennationAngle>: value is 'NaN'"),
    ("em-delay-nan", "<emDelay>0.01<", "<emDelay>NaN<", "model.xml:4: <emDelay>: value is 'NaN'"),
    ("damping-nan", "<damping>0.1<", "<damping>NaN<", "model.xml:5: <damping>: value is 'NaN'"),
    ("damping-1e300", "<damping>0.1<", "<damping>1e300<", "damping = 1e+300 is outside its admissible range [0, 100]"),
    ("vmax-nan", "<damping>0.1</damping>", "<damping>0.1</damping><maxContractionVelocity>NaN</maxContractionVelocity>",
     "<maxContractionVelocity>: value is 'NaN'"),
    ("percentage-change-inf", "<damping>0.1</damping>", "<damping>0.1</damping><percentageChange>INF</percentageChange>",
     "<percentageChange>: value is 'INF'"),
    ("grid-min-minus-inf", 'min="-0.5"', 'min="-INF"', "<grid>: min is '-INF'; give a finite number"),
    ("grid-max-inf", 'max="2.0"', 'max="INF"', "<grid>: max is 'INF'; give a finite number"),
    ("grid-max-nan", 'max="2.0"', 'max="NaN"', "<grid>: max is 'NaN'; give a finite number"),
    ("curve-y-inf", "<damping>0.1</damping>", '<damping>0.1</damping><curve name="tendonForceStrain"><x>0 0.1 0.2</x>'
     "<y>0 INF 1</y></curve>", "<y>: 1 of 3 values are not finite (first: value 2, 'INF')"),
    ("curve-x-nan", "<damping>0.1</damping>", '<damping>0.1</damping><curve name="activeForceLength"><x>NaN 1 1.5</x>'
     "<y>0 1 0</y></curve>", "<x>: 1 of 3 values are not finite (first: value 1, 'NaN')"),
    ("curve-parameter-inf", "<damping>0.1</damping>", "<damping>0.1</damping><curveSet>deGrooteFregly2016</curveSet>"
     "<curveParameters><passive_fiber_strain_at_one_norm_force>INF</passive_fiber_strain_at_one_norm_force>"
     "</curveParameters>", "<passive_fiber_strain_at_one_norm_force>: value is 'INF'"),
]


@pytest.mark.parametrize("old, new, needle", [c[1:] for c in MODEL_VALUES], ids=[c[0] for c in MODEL_VALUES])
def test_non_finite_or_absurd_model_value_is_exit_2(tmp_path, old, new, needle):
    run_xml = setup_in(tmp_path)
    edit(tmp_path / "model.xml", old, new)
    error_text(*invoke("run", run_xml), needle)
    error_text(*invoke("run", run_xml, "--check"), needle)
    assert not (tmp_path / "out").exists()


def _spline(values):
    def f(d):
        text = (d / "model.xml").read_text()
        start = text.index('<mtu name="flexor">0')
        end = text.index("</mtu>", start)
        (d / "model.xml").write_text(text[:start] + '<mtu name="flexor">' + " ".join(map(str, values)) + text[end:])
    return f


BAD_NAMES = [("dotdot", "../../x", "'../../x' contains a path separator"),
             ("absolute", "/tmp/x", "'/tmp/x' contains a path separator"),
             ("backslash", "a\\b", "'a\\\\b' contains a path separator"),
             ("space", "a b", "'a b' contains characters that are not allowed"),
             ("empty", "", "'' is empty"), ("dot", ".", "'.' contains characters that are not allowed"),
             ("dotdot-inside", "a..b", "'a..b' contains '..'"), ("reserved", "results.h5", "'results.h5' is reserved"),
             ("windows-reserved", "CON", "'CON' is reserved"),
             ("too-long", "t" * 101, "'tttttttttttttttttttt'... is 101 characters long; shorten it to at most 100"),
             ("leading-dash", "-rf", "'-rf' contains characters that are not allowed")]

SETUP_PROBLEMS = [
    # raw-EMG envelope settings
    ("lowpass-zero", run_edit('type="envelope"', 'type="raw" lowPass="0"'),
     "run.xml:8: <excitations>: lowPass = 0 Hz is outside (0, 1000] Hz"),
    ("lowpass-negative", run_edit('type="envelope"', 'type="raw" lowPass="-6"'), "lowPass = -6 Hz is outside (0, 1000] Hz"),
    ("lowpass-nan", run_edit('type="envelope"', 'type="raw" lowPass="nan"'), "run.xml:8: <excitations>: attribute 'lowPass' 'nan' is not a number"),
    ("lowpass-huge", run_edit('type="envelope"', 'type="raw" lowPass="1e5"'), "lowPass = 100000 Hz is outside (0, 1000] Hz"),
    ("lowpass-above-nyquist", run_edit('type="envelope"', 'type="raw" lowPass="600" bandHigh="400"'),
     "run.xml:8: <excitations>: lowPass=600 Hz is not below the Nyquist frequency of emg.sto (500 Hz); lower lowPass"),
    ("bandhigh-above-nyquist", run_edit('type="envelope"', 'type="raw" bandHigh="700"'),
     "bandHigh=700 Hz is not below the Nyquist frequency of emg.sto (500 Hz)"),
    ("bandlow-inf", run_edit('type="envelope"', 'type="raw" bandLow="INF"'), "bandLow is 'INF'; give a finite number"),
    ("lowpass-comma", run_edit('type="envelope"', 'type="raw" lowPass="6,5"'),
     "attribute 'lowPass' '6,5' is not a number"),
    # CST smoothing
    ("smoothing-nan", run_edit('type="envelope"', 'type="cst" smoothing="NaN"'), "smoothing is 'NaN'; give a finite number"),
    ("smoothing-huge", run_edit('type="envelope"', 'type="cst" smoothing="1e300"'), "smoothing = 1e+300 s is outside (0, 10] s"),
    ("smoothing-zero", run_edit('type="envelope"', 'type="cst" smoothing="0"'), "smoothing = 0 s is outside (0, 10] s"),
    ("smoothing-longer-than-record", run_edit('type="envelope"', 'type="cst" smoothing="5"'),
     "smoothing=5 s is longer than the CST record (1 s in emg.sto)"),
    # other numbers of the setup
    ("tolerance-nan", run_edit("<activation>exponential</activation>",
                               "<activation>exponential</activation><tolerance>NaN</tolerance>"),
     "run.xml:5: <tolerance>: tolerance is 'NaN'; give a finite number"),
    ("time-range-nan", run_edit('start="0.1"', 'start="NaN"'), "run.xml:13: <timeRange>: start is 'NaN'"),
    ("time-range-inf", run_edit('end="0.9"', 'end="INF"'), "<timeRange>: end is 'INF'"),
    ("weight-nan", run_edit('<channel weight="1">', '<channel weight="NaN">'), "run.xml:9: <channel>: weight is 'NaN'"),
    ("weight-negative", run_edit('<channel weight="1">', '<channel weight="-1">'),
     "run.xml:9: <channel>: weight = -1 is outside [0, inf)"),
    # splines whose lengths are not physical
    ("spline-negative-lengths", _spline([-0.3] * 5),
     "model.xml:33: <mtu name='flexor'>: its B-spline gives 101 MTU lengths that are not finite or outside (0, 5] m"),
    ("spline-huge-coefficients", _spline([1e308] * 5),
     "<mtu name='flexor'>: B-spline coefficient 1 of 5 is 1e+308, beyond +-50 m (5 such coefficients)"),
    ("spline-in-millimetres", _spline([300.0] * 5), "B-spline coefficient 1 of 5 is 300, beyond +-50 m"),
    # non-UTF-8 bytes in UTF-8 files
    ("latin1-run", lambda d: (d / "run.xml").write_bytes((d / "run.xml").read_bytes().replace(b"<trial", b"<!-- caf\xe9 --><trial")),
     "run.xml:7: byte b'\\xe9' at offset"),
    ("latin1-model", lambda d: (d / "model.xml").write_bytes((d / "model.xml").read_bytes().replace(b'name="tiny"', b'name="t\xefny"')),
     "model.xml:2: byte b'\\xef' at offset 59 is not valid UTF-8"),
    ("unknown-encoding", lambda d: (d / "run.xml").write_bytes((d / "run.xml").read_bytes().replace(b'encoding="UTF-8"', b'encoding="klingon"')),
     "run.xml:1: <?xml>: unknown encoding 'klingon'"),
    # one-row files
    ("one-row-id", lambda d: _sto(d / "id.sto", "id", ["knee_moment"], [0.3], [[1.0]]),
     "id.sto:8: joint-moment file has 1 data row(s); at least 2 are needed"),
    ("one-row-ik", lambda d: write_ik(d, np.array([0.5]), np.array([30.0])), "ik.mot:8: joint-angle file has 1 data row(s)"),
    ("one-row-emg", lambda d: write_emg(d, np.array([0.5]), np.array([0.2]), np.array([0.3])),
     "emg.sto:8: EMG envelope file has 1 data row(s)"),
] + [(f"trial-name-{i}", run_edit('name="t1"', f'name="{n}"'), f"run.xml:7: <trial>: trial name {m}")
     for i, n, m in BAD_NAMES]


@pytest.mark.parametrize("mutate, needle", [c[1:] for c in SETUP_PROBLEMS], ids=[c[0] for c in SETUP_PROBLEMS])
def test_setup_or_file_problem_is_exit_2(tmp_path, mutate, needle):
    run_xml = setup_in(tmp_path)
    mutate(tmp_path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    error_text(*invoke("run", run_xml, "--check"), needle)
    error_text(*invoke("run", run_xml), needle)
    assert not (tmp_path / "out").exists()
    assert {name: (tmp_path / name).read_bytes() for name in before} == before  # inputs untouched


def test_all_problems_of_all_files_at_once(tmp_path):
    """A gap in the EMG, a one-row ID file and IK in milliseconds: one report, three lines."""
    run_xml = setup_in(tmp_path)
    write_emg(tmp_path, np.concatenate([T_EMG[:300], T_EMG[600:]]))
    _sto(tmp_path / "id.sto", "id", ["knee_moment"], [0.3], [[1.0]])
    write_ik(tmp_path, np.arange(0, 1001, 10.0), np.full(101, 30.0))
    code, out = invoke("run", run_xml, "--check")
    error_text(code, out, "3 problems found:", "emg.sto:308: column 'time'", "ik.mot:7: column 'time'",
               "id.sto:8: joint-moment file has 1 data row")
    assert len(out.strip().splitlines()) == 4


def test_check_collects_problems_of_every_trial(tmp_path):
    run_xml = setup_in(tmp_path)
    text = run_xml.read_text()
    trial = text[text.index("  <trial"):text.index("</trial>") + len("</trial>\n")]
    run_xml.write_text(text.replace("</nmsctlRun>", trial.replace('name="t1"', 'name="t2"')
                                    .replace("id.sto", "id2.sto") + "</nmsctlRun>"))
    write_id(tmp_path, np.arange(0.0, 0.5, 0.01))
    _sto(tmp_path / "id2.sto", "id", ["knee_moment"], [0.3], [[1.0]])
    code, out = invoke("run", run_xml, "--check")
    error_text(code, out, "2 problems found:", "id.sto: column 'time'", "id2.sto:8: joint-moment file has 1 data row")


def test_negative_length_in_mtu_length_file(tmp_path):
    run_xml = setup_in(tmp_path)
    t = np.arange(0, 1.0 + 1e-9, 0.01)
    _sto(tmp_path / "lmt.sto", "lmt", ["flexor", "extensor"], t, np.column_stack([0.3 + 0 * t, np.where(t > 0.5, -0.1, 0.3)]))
    _sto(tmp_path / "ma.sto", "ma", ["flexor", "extensor"], t, np.column_stack([0.03 + 0 * t, -0.04 + 0 * t]))
    edit(run_xml, '<jointAngles file="ik.mot"/>', '<mtuLengths file="lmt.sto"/><momentArms dof="knee" file="ma.sto"/>')
    error_text(*invoke("run", run_xml, "--check"), "lmt.sto:59: column 'extensor': MTU length -0.1 m in row 52 is not in (0, 5] m (50 such rows)")


@pytest.mark.parametrize("grid, needle", [
    ('<grid name="../x" muscle="vl">', "<grid>: grid name '../x' contains a path separator"),
    ('<grid name="vl" muscle="vastus lateralis">', "<grid>: muscle name 'vastus lateralis' contains characters"),
    ('<grid name="results.h5">', "<grid>: grid name 'results.h5' is reserved"),
])
def test_decomposition_setup_names_are_checked(tmp_path, grid, needle):
    from nmsctl.errors import SetupError
    from nmsctl.setup.decompose_xml import read_decompose_setup

    (tmp_path / "rec.h5").write_bytes(b"")
    p = tmp_path / "d.xml"
    p.write_text(f'<?xml version="1.0"?>\n<nmsctlDecompose version="1">\n  {grid}<file>rec.h5</file></grid>\n'
                 "</nmsctlDecompose>\n")
    with pytest.raises(SetupError) as e:
        read_decompose_setup(p)
    assert f"d.xml:3: {needle}" in str(e.value)


@pytest.mark.parametrize("param, needle", [("bandHigh", "'INF' is not valid here (> 0 Hz)"),
                                           ("whiteningThreshold", "'INF' is not valid here (auto or >= 0)"),
                                           ("silThreshold", "'INF' is not valid here (in (0, 1))")])
def test_decomposition_parameters_must_be_finite(tmp_path, param, needle):
    from nmsctl.errors import SetupError
    from nmsctl.setup.decompose_xml import read_decompose_setup

    (tmp_path / "rec.h5").write_bytes(b"")
    p = tmp_path / "d.xml"
    p.write_text(f'<?xml version="1.0"?>\n<nmsctlDecompose version="1">\n  <grid name="vl"><file>rec.h5</file>'
                 f"<parameters><{param}>INF</{param}></parameters></grid>\n</nmsctlDecompose>\n")
    with pytest.raises(SetupError) as e:
        read_decompose_setup(p)
    assert needle in str(e.value)


@pytest.mark.parametrize("content", [b"", b"\x89HDF\r\n\x1a\n" + b"\0" * 100, b"not hdf5 at all"],
                         ids=["empty", "truncated", "text"])
def test_report_on_a_corrupt_results_file_is_exit_2(tmp_path, content):
    run_xml = setup_in(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "results.h5").write_bytes(content)
    code, out = invoke("report", run_xml, "-o", tmp_path / "rep")
    error_text(code, out, "out/results.h5: cannot be read as nmsctl results", "run `nmsctl run` again")


def test_every_missing_channel_at_once(tmp_path):
    """Both MTUs lack a channel: both are named in one report (not one per attempt). The MTU with
    no mapping is listed by the setup's <unmappedMTUs> problem (one for all such MTUs)."""
    run_xml = setup_in(tmp_path)
    _sto(tmp_path / "emg.sto", "emg", ["flexr", "extt"], T_EMG, np.full((T_EMG.size, 2), 0.2))
    code, out = invoke("run", run_xml, "--check")
    error_text(code, out, "2 problems found:",
               "run.xml:8: <unmappedMTUs>: 1 of the model's MTUs have no EMG channel (no <mtu> mapping in "
               "<excitations> and no channel of their name in emg.sto): flexor (did you mean channel 'flexr'?)",
               "emg.sto:7: column 'ext': MTU 'extensor' mapped to channel 'ext'")


@pytest.mark.parametrize("old, new, needle", [
    ('<leastSquares starts="2" maxEvaluations="400"/>', "<simulatedAnnealing><T>NaN</T></simulatedAnnealing>",
     "cal.xml:6: <T>: T is 'NaN'; give a finite number"),
    ('lo="0.3" hi="3"', 'lo="NaN" hi="3"', "cal.xml:9: <absolute>: lo is 'NaN'; give a finite number"),
    ('lo="0.3" hi="3"', 'lo="0.3" hi="INF"', "<absolute>: hi is 'INF'"),
    ("<tendon>stiff</tendon>", "<tendon>stiff</tendon><tolerance>NaN</tolerance>", "<tolerance>: tolerance is 'NaN'"),
], ids=["annealing-T-nan", "lo-nan", "hi-inf", "tolerance-nan"])
def test_calibration_setup_numbers_must_be_finite(tmp_path, old, new, needle):
    from cases import CAL_SILENT as CAL

    setup_in(tmp_path)
    text = CAL.format(optimizer='<leastSquares starts="2" maxEvaluations="400"/>')
    (tmp_path / "cal.xml").write_text(text.replace(old, new, 1))
    error_text(*invoke("calibrate", tmp_path / "cal.xml"), needle)
    assert not (tmp_path / "cal").exists()


def test_schema_problems_do_not_hide_missing_files(tmp_path):
    run_xml = setup_in(tmp_path)
    edit(run_xml, "<tendon>elastic</tendon>", "<tendn>elastic</tendn>")
    edit(run_xml, 'file="ik.mot"', 'file="ik_missing.mot"')
    code, out = invoke("run", run_xml, "--check")
    error_text(code, out, "2 problems found:", "run.xml:4: <tendn>: unknown or misplaced element",
               "run.xml:11: <jointAngles>: file 'ik_missing.mot' not found")


def test_read_problems_of_every_file_of_a_trial_at_once(tmp_path):
    run_xml = setup_in(tmp_path)
    edit(tmp_path / "emg.sto", "0.001\t", "0.001x\t")
    edit(tmp_path / "id.sto", "endheader\n", "")
    code, out = invoke("run", run_xml, "--check")
    error_text(code, out, "2 problems found:", "emg.sto:9: column 'time': '0.001x' in row 2",
               "id.sto:", "no 'endheader' line ends the header")


def test_calibration_reports_every_trial_before_optimising(tmp_path):
    from cases import CAL_SILENT as CAL

    setup_in(tmp_path)
    text = CAL.format(optimizer='<leastSquares starts="2" maxEvaluations="400"/>')
    trial = text[text.index("  <trial"):text.index("</trial>") + len("</trial>\n")]
    text = text.replace("</nmsctlCalibration>", trial.replace('name="t1"', 'name="t2"').replace("id.sto", "id2.sto")
                        + "</nmsctlCalibration>")
    (tmp_path / "cal.xml").write_text(text)
    write_id(tmp_path, np.arange(0.0, 0.5, 0.01))
    _sto(tmp_path / "id2.sto", "id", ["knee_moment"], [0.3], [[1.0]])
    code, out = invoke("calibrate", tmp_path / "cal.xml")
    error_text(code, out, "2 problems found:", "id.sto: column 'time'", "id2.sto:8: joint-moment file has 1 data row")
    assert not (tmp_path / "cal").exists()


def _raw(d, flexor, ext, t=T_EMG):
    write_emg(d, t, flexor, ext)
    edit(d / "run.xml", 'type="envelope"', 'type="raw" bandLow="20" bandHigh="400"')


def _short_raw(d, rng):
    t = np.arange(12) / 1000.0  # 12 ms of everything
    _raw(d, rng.normal(size=12), rng.normal(size=12), t)
    write_ik(d, t, np.full(12, 30.0))
    write_id(d, t)


@pytest.mark.parametrize("make, needle", [
    (lambda d, rng: _raw(d, rng.normal(size=T_EMG.size), np.zeros(T_EMG.size)),
     "emg.sto:7: column 'ext': raw EMG is constant over the whole file (a disconnected electrode?)"),
    (_short_raw, "emg.sto: column 'time': raw EMG record of 12 samples spans 0.011 s, too short for an envelope "
                 "low-passed at 6 Hz (lowPass of <excitations>, run.xml line 8), which needs at least 0.167 s"),
], ids=["flat-mapped-channel", "too-short-for-filters"])
def test_raw_emg_that_has_no_envelope_is_exit_2(tmp_path, rng, make, needle):
    run_xml = setup_in(tmp_path)
    make(tmp_path, rng)
    edit(run_xml, '<timeRange start="0.1" end="0.9"/>', "")
    error_text(*invoke("run", run_xml), needle)


def test_unused_flat_raw_channel_is_fine(tmp_path, rng):
    """The flexor's channel is flat but the mapping gives flexor no excitation: nothing to complain about."""
    run_xml = setup_in(tmp_path)
    _raw(tmp_path, np.zeros(T_EMG.size), rng.normal(size=T_EMG.size))
    edit(run_xml, '<mtu name="extensor">', '<mtu name="flexor"/><mtu name="extensor">')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out


@pytest.mark.parametrize("name, reason", [("../knee", "contains a path separator"), ("CON", "is reserved"),
                                          ("knee angle", "contains characters that are not allowed")])
def test_unsafe_model_dof_name_is_found_before_any_work(tmp_path, name, reason):
    """A DOF name becomes <trial>/moment_arms_<dof>.sto: the run used to compute everything and
    then fail at the write with a message naming no file."""
    run_xml = setup_in(tmp_path)
    for f in ("model.xml",):
        edit(tmp_path / f, '<dof name="knee">', f'<dof name="{name}">')
        edit(tmp_path / f, '<grid dof="knee"', f'<grid dof="{name}"')
    edit(tmp_path / "ik.mot", "time\tknee", f"time\t{name}")
    edit(tmp_path / "id.sto", "time\tknee_moment", f"time\t{name}_moment")
    for args in (["run", run_xml, "--check"], ["run", run_xml]):
        error_text(*invoke(*args), f"model.xml:30: <dof name='{name}'>: DOF name '{name}' {reason}")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("old, new, needle", [
    ('<mtu name="extensor"><channel weight="1">ext</channel></mtu>',
     '<mtu name="extensor"><channel weight="1">ext</channel></mtu><mtu name="extensor"><channel>flexor</channel></mtu>',
     "run.xml:9: <mtu name='extensor'>: MTU 'extensor' is mapped twice (also line 9)"),
    ('<jointAngles file="ik.mot"/>', '<jointAngles file="ik.mot"><dof name="kne" column="knee"/></jointAngles>',
     "run.xml:11: <dof name='kne'>: DOF 'kne' is not in the model; did you mean 'knee'?"),
    ('<jointMoments file="id.sto"/>', '<jointMoments file="id.sto"><dof name="kne" column="knee_moment"/></jointMoments>',
     "run.xml:12: <dof name='kne'>: DOF 'kne' is not in the model"),
    ('<jointMoments file="id.sto"/>', '<jointMoments file="id.sto"><dof name="knee" column="a"/>'
     '<dof name="knee" column="knee_moment"/></jointMoments>', "<dof name='knee'>: DOF 'knee' given twice"),
], ids=["mtu-mapped-twice", "angle-column-of-unknown-dof", "moment-column-of-unknown-dof", "moment-dof-twice"])
def test_mapping_typos_are_not_ignored(tmp_path, old, new, needle):
    """A second <mtu> mapping replaced the first, and a <dof column> for a misspelt DOF was ignored."""
    run_xml = setup_in(tmp_path)
    edit(run_xml, old, new)
    error_text(*invoke("run", run_xml, "--check"), needle)


def test_dof_listed_twice_is_exit_2(tmp_path):
    """<dofs>knee knee</dofs>: the run computed everything, then stopped with an internal error."""
    from cases import CAL_SETUP_CHECKS as CAL

    run_xml = setup_in(tmp_path)
    edit(run_xml, "<tendon>elastic</tendon>", "<tendon>elastic</tendon><dofs>knee knee</dofs>")
    error_text(*invoke("run", run_xml), "run.xml:4: <dofs>: DOF 'knee' listed twice")
    (tmp_path / "cal.xml").write_text(CAL.replace("<dofs>knee</dofs>", "<dofs>knee knee</dofs>"))
    error_text(*invoke("calibrate", tmp_path / "cal.xml"), "cal.xml:8: <dofs>: DOF 'knee' listed twice in this step")
    assert not (tmp_path / "out").exists() and not (tmp_path / "cal").exists()


@pytest.mark.parametrize("content, needle", [
    ("0.5\n0.2\n", "ev.txt:2: <--events>: event time 0.2 s is not after the one on line 1 (0.5 s)"),
    ("0.2\n0.2\n", "ev.txt:2: <--events>: event time 0.2 s is not after"),
    ("# nothing\n\n", "ev.txt: <--events>: no event times in the file"),
], ids=["unsorted", "repeated", "empty"])
def test_report_events_must_increase(tmp_path, content, needle):
    """--events was sorted silently (<cycleStarts> must increase) and an empty file accepted."""
    run_xml = setup_in(tmp_path)
    (tmp_path / "ev.txt").write_text(content)
    error_text(*invoke("report", run_xml, "--events", tmp_path / "ev.txt", "-o", tmp_path / "rep"), needle)
    assert not (tmp_path / "rep").exists()
