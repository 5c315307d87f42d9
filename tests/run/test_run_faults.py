"""Issue 21, items 6, 7, 10 and 11: run inputs that gave a wrong or no result without a clear word.

Each case edits the minimal set-up (tests/minimal.py) or the shipped two-DOF walk36 example and
asserts the outcome at ``run`` and at ``run --check`` alike: exit 2 with one line naming the file,
the line and the element and the fix (nothing written), or exit 0 with one warning line that gives
the evidence.
"""
from __future__ import annotations

import json
import re

import numpy as np
import pytest
from badinput import (
    T_EMG,
    T_KIN,
    edit,
    error_text,
    invoke,
    setup_in,
    walk36_columns,
    walk36_in,
    warning_lines,
    write_emg,
    write_ik,
)
from minimal import _sto

HYBRID = '<mode type="hybrid">{}</mode>\n  <trial name='


def _mode(d, inner="", **subs):
    edit(d / "run.xml", "  <trial name=", "  " + HYBRID.format(inner))
    for old, new in subs.items():
        edit(d / "run.xml", old, new)


def _ceinms09_with(d, mode_attrs='type="hybrid"'):
    edit(d / "run.xml", "<tendon>elastic</tendon>", "<tendon>stiff</tendon><compatibility>ceinms09</compatibility>")
    edit(d / "run.xml", "  <trial name=", f"  <mode {mode_attrs}/>\n  <trial name=")


def _execution_alpha(d, alpha):
    (d / "exe.xml").write_text('<?xml version="1.0"?>\n<execution>\n  <NMSmodel>\n    <type>\n      <hybrid>\n'
                               f'        <alpha>{alpha}</alpha><beta>0</beta><gamma>0</gamma>\n'
                               "      </hybrid>\n    </type>\n  </NMSmodel>\n</execution>\n")
    edit(d / "run.xml", "  <trial name=", '  <mode file="exe.xml"/>\n  <trial name=')


def _id_with_one_sample(d, value, row=50):
    m = 10 * np.sin(2 * np.pi * T_KIN)
    m[row] = value
    _sto(d / "id.sto", "id", ["knee_moment"], T_KIN, m[:, None])


def _long_spline(d, last):
    """The flexor's spline over a wider grid (-0.5..6 rad, 7 nodes): the trial (0.2-1 rad) never
    reaches its last coefficients, which used to be accepted whatever they were."""
    text = (d / "model.xml").read_text()
    text = text.replace('<grid dof="knee" min="-0.5" max="2.0" nodes="3"/>', '<grid dof="knee" min="-0.5" max="6.0" nodes="7"/>')
    h = 6.5 / 6
    knots = -0.5 + h * np.arange(-1, 8)
    flexor = [repr(float(v)) for v in 0.30 - 0.03 * knots]
    extensor = [repr(float(v)) for v in 0.29 + 0.04 * knots]
    flexor[-1] = last
    for name, coefs in (("flexor", flexor), ("extensor", extensor)):
        start = text.index(f'<mtu name="{name}">', text.index("<bsplines>"))
        stop = text.index("</mtu>", start)
        text = text[:start] + f'<mtu name="{name}">' + " ".join(coefs) + text[stop:]
    (d / "model.xml").write_text(text)


ERRORS = [
    # item 6: CEINMS 0.9 compatibility is open loop only; with a closed-loop mode it was dropped silently
    ("ceinms09-with-hybrid", lambda d: _ceinms09_with(d),
     ["run.xml:4: <compatibility>: ceinms09 compatibility reproduces CEINMS 0.9's open-loop evaluation only, but "
      "<mode> (line 7) asks for hybrid", "remove <compatibility> or the <mode>"]),
    ("ceinms09-with-static-optimisation", lambda d: _ceinms09_with(d, 'type="staticOptimisation"'),
     ["<compatibility>: ceinms09 compatibility", "asks for staticOptimisation"]),
    # item 10: closed-loop weights that track nothing
    ("closed-loop-all-weights-zero", lambda d: _mode(d, "<momentWeight>0</momentWeight><trackingWeight>0</trackingWeight>"
                                                       "<excitationWeight>0</excitationWeight>"),
     ["run.xml:7: <momentWeight>: momentWeight = 0 leaves the joint moments out of the closed-loop objective",
      "give momentWeight > 0"]),
    ("closed-loop-moment-weight-zero", lambda d: _mode(d, "<momentWeight>0</momentWeight>"),
     ["run.xml:7: <momentWeight>: momentWeight = 0"]),
    ("ceinms-execution-alpha-zero", lambda d: _execution_alpha(d, "0"),
     ["exe.xml:6: <alpha>: alpha = 0 (CEINMS' moment weight) leaves the joint moments out"]),
    # item 10: a single corrupt sample in the inverse-dynamics moments (R2 nan, RMSE inf, exit 0)
    ("id-one-1e300-sample", lambda d: _id_with_one_sample(d, 1e300),
     ["id.sto:58: column 'knee_moment': joint moment 1e+300 N*m in row 51 is beyond 5000 N*m (1 such row; a corrupt "
      "value?): remove or interpolate it"]),
    ("id-one-spike-in-a-long-file", lambda d: _sto(d / "id.sto", "id", ["knee_moment"], np.arange(0, 1.0 + 1e-9, 0.001),
                                                   np.where(np.arange(1001) == 700, 2000.0,
                                                            10 * np.sin(2 * np.pi * np.arange(0, 1.0 + 1e-9, 0.001)))[:, None]),
     ["id.sto:708: column 'knee_moment': 1 joint-moment sample(s) more than 100 times the column's normal range "
      "(the largest, 2000 in row 701)"]),
    ("id-in-newton-millimetres", lambda d: _sto(d / "id.sto", "id", ["knee_moment"], T_KIN,
                                                (1e5 * np.sin(2 * np.pi * T_KIN))[:, None]),
     ["id.sto:", "column 'knee_moment'", "joint moment 1e+05 N*m in row 26 is beyond 5000 N*m (98 such rows; N*mm given?)"]),
    # item 10: a B-spline coefficient the trial does not reach was accepted whatever it was
    ("spline-coefficient-1e300", lambda d: _long_spline(d, "1e300"),
     ["model.xml:35: <mtu name='flexor'>: B-spline coefficient 9 of 9 is 1e+300", "beyond +-50 m",
      "they are MTU lengths in metres"]),
]


@pytest.mark.parametrize("mutate, needles", [c[1:] for c in ERRORS], ids=[c[0] for c in ERRORS])
@pytest.mark.parametrize("check", [False, True], ids=["run", "check"])
def test_run_input_is_an_error(tmp_path, mutate, needles, check):
    run_xml = setup_in(tmp_path)
    mutate(tmp_path)
    error_text(*invoke("run", run_xml, *(["--check"] if check else [])), *needles)
    assert not (tmp_path / "out").exists()


def test_long_spline_with_sane_coefficients_runs(tmp_path):
    """The wide-grid spline of the 1e300 case, with its own last coefficient: accepted."""
    run_xml = setup_in(tmp_path)
    _long_spline(tmp_path, repr(0.30 - 0.03 * (-0.5 + 6.5 / 6 * 7)))
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out


def test_ceinms09_with_an_open_loop_mode_is_still_the_compatibility_run(tmp_path):
    run_xml = setup_in(tmp_path)
    _ceinms09_with(tmp_path, 'type="openLoop"')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out


@pytest.mark.parametrize("check", [False, True], ids=["run", "check"])
def test_moments_missing_for_a_modelled_dof_is_an_error_up_front(tmp_path, check):
    """Item 11: an ID file with only the knee column for a knee + ankle model was an internal
    error at write time (``NaN or inf values in columns ['ankle_angle_r']``), and --check passed."""
    walk36_columns(tmp_path, "id.sto", ["knee_angle_r_moment"])
    repo_id = str(walk36_in(tmp_path).read_text().split('<jointMoments file="')[1].split('"')[0])
    setup = walk36_in(tmp_path, {repo_id: str(tmp_path / "id.sto")})
    out = error_text(*invoke("run", setup, *(["--check"] if check else [])),
                     "walk36.xml:25: <jointMoments>: trial 'walk36': no joint-moment column for DOF 'ankle_angle_r' "
                     "in id.sto",
                     "looked for 'ankle_angle_r', 'ankle_angle_r_moment', 'ankle_angle_r_force'",
                     "<dof name=\"ankle_angle_r\" column=\"...\"/>", "leave the DOF out with <dofs>")
    assert "knee_angle_r'" not in out.split("no joint-moment column for DOF")[1].split("\n")[0].split(";")[0]
    assert not (tmp_path / "out").exists()


def test_moments_for_every_dof_across_two_files_are_fine(tmp_path):
    """CEINMS' layout: one moment file per DOF; together they cover the model."""
    walk36_columns(tmp_path, "id.sto", ["knee_angle_r_moment"])
    (tmp_path / "id.sto").rename(tmp_path / "knee.sto")
    walk36_columns(tmp_path, "id.sto", ["ankle_angle_r_moment"])
    repo_id = str(walk36_in(tmp_path).read_text().split('<jointMoments file="')[1].split('"')[0])
    setup = walk36_in(tmp_path, {f'<jointMoments file="{repo_id}"/>':
                                 f'<jointMoments file="{tmp_path / "knee.sto"}"/><jointMoments file="{tmp_path / "id.sto"}"/>'})
    code, out = invoke("run", setup, "--check")
    assert code == 0, out


# ---- item 7: the declared unit of the joint angles against their values ----------------------

def test_radians_declared_as_degrees_in_the_setup_give_a_loud_warning(tmp_path):
    """``<jointAngles unit="deg">`` on a file in radians ran unwarned (R2 0.25 / -0.35 on walk36)."""
    run_xml = setup_in(tmp_path)
    write_ik(tmp_path, knee_deg=0.6 + 0.4 * np.sin(2 * np.pi * T_KIN))  # radians, header says degrees
    edit(run_xml, '<jointAngles file="ik.mot"/>', '<jointAngles file="ik.mot" unit="deg"/>')
    for args in (["--check"], []):
        code, out = invoke("run", run_xml, *args)
        assert code == 0, out
        lines = [w for w in warning_lines(out) if "look like radians" in w]
        assert lines == ["warning: t1: ik.mot: joint angles read as degrees (unit=\"deg\" in run.xml line 11) all lie "
                         "within +-3.14 degrees although they move (column 'knee' spans 0.2 to 1 degrees): they look "
                         "like radians; if they are, set <jointAngles unit=\"rad\"> (a joint that moves by less than "
                         "3.14 degrees over the trial is rare)"], out
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert lines[0][len("warning: "):] in metrics["trials"]["t1"]["warnings"]


def test_walk36_in_radians_declared_as_degrees_warns_with_every_column(tmp_path):
    """The adversarial case itself: walk36's angles converted to radians, unit="deg" declared."""
    repo = walk36_in(tmp_path).read_text().split('<jointAngles file="')[1].split('"')[0]
    lines = open(repo).read().splitlines()
    end = lines.index("endheader")
    rows = [[float(v) for v in line.split("\t")] for line in lines[end + 2:] if line.strip()]
    data = np.radians(np.array(rows)[:, 1:])
    _sto(tmp_path / "ik.sto", "ik", lines[end + 1].split("\t")[1:], np.array(rows)[:, 0], data, in_degrees=True)
    setup = walk36_in(tmp_path, {f'<jointAngles file="{repo}"/>': f'<jointAngles file="{tmp_path / "ik.sto"}" unit="deg"/>'})
    code, out = invoke("run", setup, "--check")
    assert code == 0, out
    (line,) = [w for w in warning_lines(out) if "look like radians" in w]
    span = re.search(r"column '(\w+)' spans (\S+) to (\S+) degrees", line)
    assert span and span.group(1) in ("knee_angle_r", "ankle_angle_r")
    assert float(span.group(3)) - float(span.group(2)) > 0.5


def test_small_degree_angles_of_a_still_joint_declared_as_degrees_pass_quietly(tmp_path):
    """A joint held still (range of motion 0.05 degrees) declared in degrees: no second-guessing."""
    run_xml = setup_in(tmp_path)
    write_ik(tmp_path, knee_deg=0.5 + 0.025 * np.sin(2 * np.pi * T_KIN))
    edit(run_xml, '<jointAngles file="ik.mot"/>', '<jointAngles file="ik.mot" unit="deg"/>')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0 and not [w for w in warning_lines(out) if "radians" in w], out


@pytest.mark.parametrize("unit_attr, source", [(' unit="rad"', "unit in run.xml"),
                                               ("", "inDegrees=no in its header")])
def test_degrees_of_tens_declared_as_radians_are_an_error(tmp_path, unit_attr, source):
    """The converse: values of tens read as radians (an ankle of 10-40 degrees) are impossible."""
    run_xml = setup_in(tmp_path)
    write_ik(tmp_path, knee_deg=25 + 15 * np.sin(2 * np.pi * T_KIN), in_degrees=False)
    edit(run_xml, '<jointAngles file="ik.mot"/>', f'<jointAngles file="ik.mot"{unit_attr}/>')
    error_text(*invoke("run", run_xml, "--check"), "ik.mot:", "column 'knee'", f"read as radians ({source})",
               "is beyond +-180 degrees")


# ---- item 10: envelopes that are far too small to be normalised -----------------------------

def test_envelopes_peaking_at_two_percent_in_every_channel_give_one_warning(tmp_path):
    run_xml = setup_in(tmp_path)
    write_emg(tmp_path, flexor=0.05 * (0.2 + 0.2 * np.sin(2 * np.pi * T_EMG) ** 2),
              ext=0.05 * (0.1 + 0.3 * np.cos(2 * np.pi * T_EMG) ** 2))
    edit(run_xml, '<mtu name="extensor">', '<mtu name="flexor"><channel>flexor</channel></mtu><mtu name="extensor">')
    for args in (["--check"], []):
        code, out = invoke("run", run_xml, *args)
        assert code == 0, out
        lines = [w for w in warning_lines(out) if "very low" in w]
        assert lines == ["warning: t1: emg.sto: the envelopes look unnormalised or very low: the highest peak of the 2 "
                         "channels used is 0.02 (column 'flexor' at 0.25 s), below 0.1; MVC-normalised envelopes of a task "
                         "peak at 0.3-1 in some muscle: normalise to a maximal contraction or to the session's "
                         "maximum (or calibrate the strength)"], out
        assert not [w for w in warning_lines(out) if "volts" in w]


def test_one_low_channel_beside_normalised_ones_gets_no_low_envelope_warning(tmp_path):
    """Real MVC-normalised files have single channels peaking at 0.03 (CEINMS' FastWalking)."""
    run_xml = setup_in(tmp_path)
    write_emg(tmp_path, flexor=0.03 * np.sin(2 * np.pi * T_EMG) ** 2)
    edit(run_xml, '<mtu name="extensor">', '<mtu name="flexor"><channel>flexor</channel></mtu><mtu name="extensor">')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0 and not [w for w in warning_lines(out) if "very low" in w], out
