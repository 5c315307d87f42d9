"""Calibration setups whose values the model, the optimiser or the objective cannot take.

Each case used to be an internal error (exit 1), a calibrated model that ``nmsctl run`` then
refused, or a silent result (an objective that ignores a DOF, a negative penalty weight). Each
must now be exit 2 with one line naming the setup's line and element and how to fix it, before
any work, and nothing may be written.
"""
from __future__ import annotations

import pytest
from badinput import error_text, invoke, setup_in
from cases import CAL_SETUP_CHECKS as CAL
from conftest import REPO

PARAMETER = '<parameter name="strengthCoefficient" sharing="global"><absolute lo="0.5" hi="2"/></parameter>'


def _param(name, mode, lo, hi, sharing="global"):
    return f'<parameter name="{name}" sharing="{sharing}"><{mode} lo="{lo}" hi="{hi}"/></parameter>'


# (id, replacement of PARAMETER, needles); the minimal model's values: c1 -0.5 / -0.6,
# emDelay 0.01, percentageChange 0.15 (default), shapeFactor -1 / -0.5, optimalFibreLength 0.1 / 0.08
RANGES = [
    ("damping-above-the-model-range", _param("damping", "absolute", 200, 500),
     ["cal.xml:10: <absolute>: range [200, 500] for damping leaves its admissible range [0, 100]"]),
    ("vmax-above-the-model-range", _param("maxContractionVelocity", "absolute", 50, 300),
     ["range [50, 300] for maxContractionVelocity leaves its admissible range (0, 100]"]),
    ("vmax-zero", _param("maxContractionVelocity", "absolute", 0, 20),
     ["range [0, 20] for maxContractionVelocity leaves its admissible range (0, 100]"]),
    ("damping-negative", _param("damping", "absolute", -0.1, 0.1),
     ["range [-0.1, 0.1] for damping leaves its admissible range [0, 100]"]),
    ("strength-1e300", _param("strengthCoefficient", "absolute", 0.5, "1e300"),
     ["range [0.5, 1e+300] for strengthCoefficient leaves its admissible range (0, 100]"]),
    ("c1-relative-crosses-minus-one", _param("c1", "relative", 0.5, 3, "single"),
     ["cal.xml:10: <relative>: relative range [0.5, 3] for c1 gives c1 = -1.5 for MTU 'flexor' (model value -0.5), "
      "outside its admissible range (-1, 0); give factors inside (0, 1.666) for this step's MTUs"]),
    ("emdelay-relative-beyond-1-s", _param("emDelay", "relative", 1, 200),
     ["relative range [1, 200] for emDelay gives emDelay = 2 for MTU 'flexor'", "give factors inside (0, 100]"]),
    ("percentage-change-relative-beyond-1", _param("percentageChange", "relative", 0.5, 10),
     ["gives percentageChange = 1.5 for MTU 'flexor' (model value 0.15)", "give factors inside (0, 6.666]"]),
    ("shape-factor-relative-below-minus-3", _param("shapeFactor", "relative", 0.5, 4),
     ["gives shapeFactor = -4 for MTU 'flexor' (model value -1)", "(-3, 0]"]),
    ("fibre-length-relative-beyond-1-m", _param("optimalFibreLength", "relative", 1, 20, "single"),
     ["gives optimalFibreLength = 2 for MTU 'flexor' (model value 0.1)", "give factors inside (0, 10]"]),
]


@pytest.mark.parametrize("new, needles", [c[1:] for c in RANGES], ids=[c[0] for c in RANGES])
def test_calibration_range_the_model_cannot_take_is_exit_2(tmp_path, new, needles):
    """A range the model reader refuses used to reach the forward model (internal error) or the
    calibrated model file (which ``nmsctl run`` then refused)."""
    setup_in(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL.replace(PARAMETER, new))
    error_text(*invoke("calibrate", tmp_path / "cal.xml"), *needles)
    assert not (tmp_path / "cal").exists()


def test_calibration_range_inside_the_model_range_still_runs(tmp_path):
    setup_in(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL.replace(PARAMETER, _param("c1", "relative", 0.5, 1.6, "single")
                                                  + _param("damping", "absolute", 0, 100)))
    code, out = invoke("calibrate", tmp_path / "cal.xml")
    assert code == 0, out
    code, out = invoke("run", tmp_path / "run.xml", "--check", "--model", tmp_path / "cal" / "calibrated_model.xml")
    assert code == 0, out


OBJECTIVE = [
    ("starts-beyond-the-budget", ('starts="1"', 'starts="100000000000000000000"'),
     "cal.xml:6: <leastSquares>: starts=100000000000000000000 exceeds maxEvaluations=20: every start needs"),
    ("annealing-T-zero", ('<leastSquares starts="1" maxEvaluations="20" polishEvaluations="0"/>',
                          "<simulatedAnnealing><T>0</T></simulatedAnnealing>"), "cal.xml:6: <T>: T = 0 must be > 0"),
    ("annealing-T-negative", ('<leastSquares starts="1" maxEvaluations="20" polishEvaluations="0"/>',
                              "<simulatedAnnealing><T>-5</T></simulatedAnnealing>"), "cal.xml:6: <T>: T = -5 must be > 0"),
    ("annealing-epsilon-negative", ('<leastSquares starts="1" maxEvaluations="20" polishEvaluations="0"/>',
                                    "<simulatedAnnealing><epsilon>-1</epsilon></simulatedAnnealing>"),
     "cal.xml:6: <epsilon>: epsilon = -1 must be >= 0"),
    ("tolerance-zero", ("<tendon>stiff</tendon>", "<tendon>elastic</tendon><tolerance>0</tolerance>"),
     "cal.xml:4: <tolerance>: 0 must be in (0, 0.01)"),
    ("tolerance-negative", ("<tendon>stiff</tendon>", "<tendon>elastic</tendon><tolerance>-1</tolerance>"),
     "<tolerance>: -1 must be in (0, 0.01)"),
    ("tolerance-huge", ("<tendon>stiff</tendon>", "<tendon>elastic</tendon><tolerance>5</tolerance>"),
     "<tolerance>: 5 must be in (0, 0.01)"),
    ("prior-weight-inf", ('weight="100"/>', 'weight="100"/><prior weight="1e400"/>'),
     "cal.xml:9: <prior>: weight is '1e400'; give a finite number"),
    ("band-weight-negative", ('weight="100"', 'weight="-100"'),
     "cal.xml:9: <fibreLengthBand>: weight=-100 must be >= 0"),
    ("failure-weight-negative", ('weight="100"/>', 'weight="100"/><failedEquilibriumWeight>-5</failedEquilibriumWeight>'),
     "cal.xml:9: <failedEquilibriumWeight>: -5 must be >= 0"),
]


@pytest.mark.parametrize("edit_, needle", [c[1:] for c in OBJECTIVE], ids=[c[0] for c in OBJECTIVE])
def test_calibration_objective_value_the_optimiser_cannot_take_is_exit_2(tmp_path, edit_, needle):
    setup_in(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL.replace(*edit_, 1))
    error_text(*invoke("calibrate", tmp_path / "cal.xml"), needle)
    assert not (tmp_path / "cal").exists()


def test_step_dof_without_recorded_moments_is_exit_2(tmp_path):
    """The ankle is fitted but the trial's inverse dynamics has no ankle column: the objective
    used to ignore the ankle silently (R2 nan, its parameters left at their start, exit 0)."""
    src = (REPO / "setups" / "calibrate_example_walk36.xml").read_text()
    src = src.replace("../models/", f"{REPO}/models/").replace("../example_data/", f"{REPO}/example_data/")
    src = src.replace("../results/calibrate_example_walk36", "cal").replace(f"{REPO}/example_data/walk36/id.sto",
                                                                             "id.sto")
    lines = (REPO / "example_data" / "walk36" / "id.sto").read_text().splitlines()
    end = next(k for k, line in enumerate(lines) if line.strip().lower() == "endheader")
    labels = lines[end + 1].split("\t")
    drop = labels.index("ankle_angle_r_moment")
    body = ["\t".join(c for k, c in enumerate(line.split("\t")) if k != drop) for line in lines[end + 1:]]
    (tmp_path / "id.sto").write_text("\n".join(lines[:end + 1] + body).replace(f"nColumns={len(labels)}",
                                                                                f"nColumns={len(labels) - 1}") + "\n")
    (tmp_path / "cal.xml").write_text(src)
    code, out = invoke("calibrate", tmp_path / "cal.xml")
    error_text(code, out, "cal.xml:", "<step name='knee_ankle'>: DOF 'ankle_angle_r' has no recorded moment in any "
               "calibration trial", "id.sto", "<dof name=... column=.../>")
    assert not (tmp_path / "cal").exists()


def _two_walk_trials_second_without_ankle(tmp_path, extra: str) -> str:
    """The example's calibration on walk36 6-10 s and a second trial (10-14 s) whose moment file
    has no ankle column; ``extra`` goes before </nmsctlCalibration>. Returns the setup text."""
    import re

    src = (REPO / "setups" / "calibrate_example_walk36.xml").read_text()
    src = src.replace("../models/", f"{REPO}/models/").replace("../example_data/", f"{REPO}/example_data/")
    src = src.replace("../results/calibrate_example_walk36", "cal")
    trial = re.search(r'  <trial name="walk36">.*?</trial>\n', src, re.S).group(0)
    second = (trial.replace('name="walk36"', 'name="walk36b"').replace(f"{REPO}/example_data/walk36/id.sto", "id.sto")
              .replace('<timeRange start="6" end="10"/>', '<timeRange start="10" end="14"/>'))
    src = src.replace(trial, trial + second).replace("</nmsctlCalibration>", f"  {extra}\n</nmsctlCalibration>")
    lines = (REPO / "example_data" / "walk36" / "id.sto").read_text().splitlines()
    end = next(k for k, line in enumerate(lines) if line.strip().lower() == "endheader")
    labels = lines[end + 1].split("\t")
    drop = labels.index("ankle_angle_r_moment")
    body = ["\t".join(c for k, c in enumerate(line.split("\t")) if k != drop) for line in lines[end + 1:]]
    (tmp_path / "id.sto").write_text("\n".join(lines[:end + 1] + body).replace(f"nColumns={len(labels)}",
                                                                                f"nColumns={len(labels) - 1}") + "\n")
    return src


def test_trial_bootstrap_whose_draws_miss_a_dofs_moments_is_exit_2(tmp_path):
    """A replicate drawing only walk36b (no ankle moments) would fit no ankle and put the start
    values into the band: refused before any work, counting the replicates and naming the first."""
    src = _two_walk_trials_second_without_ankle(tmp_path, '<uncertainty bootstrap="20" seed="3"/>')
    (tmp_path / "cal.xml").write_text(src)
    code, out = invoke("calibrate", tmp_path / "cal.xml")
    error_text(code, out, "cal.xml:", "bootstrap replicates (seed 3; the first", "draws walk36b, walk36b",
               "DOF 'ankle_angle_r' of step", 'over="cycles"')
    assert not (tmp_path / "cal").exists()


def test_dof_whose_moments_only_one_trial_has_is_exit_2_with_leave_one_out(tmp_path):
    """Two trials, the second without ankle moments, and leave-one-trial-out: the fold without the
    first would fit no ankle (its parameters reported at the start), so it is refused up front."""
    src = _two_walk_trials_second_without_ankle(tmp_path, '<validation leaveOneTrialOut="true"/>')
    (tmp_path / "cal.xml").write_text(src)
    code, out = invoke("calibrate", tmp_path / "cal.xml")
    error_text(code, out, "cal.xml:", "DOF 'ankle_angle_r' has recorded moments only in trial 'walk36'",
               "leave-one-trial-out fold without 'walk36'", 'leaveOneTrialOut="false"')
    assert not (tmp_path / "cal").exists()
    # without leave-one-trial-out the same trials pass the check (the ankle is fitted on walk36)
    from nmsctl.calibration.calibrate import preload_trials
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    (tmp_path / "cal.xml").write_text(src.replace('<validation leaveOneTrialOut="true"/>', ""))
    setup = read_calibration_setup(tmp_path / "cal.xml")
    preload_trials(setup, setup.model, {})


def test_calibration_prints_the_trials_input_warnings(tmp_path):
    """calibrate fitted on clipped excitations (and every other input warning run prints) silently."""
    import json

    import numpy as np
    from badinput import T_EMG, warning_lines, write_emg

    setup_in(tmp_path)
    write_emg(tmp_path, ext=np.where(np.arange(T_EMG.size) % 20 == 0, 1.2, 0.3))
    (tmp_path / "cal.xml").write_text(CAL)
    code, out = invoke("calibrate", tmp_path / "cal.xml")
    assert code == 0, out
    line = "t1: emg.sto: column 'ext': 51 of 1001 samples above 1 (max 1.2 at 0 s); clipped to 1"
    assert warning_lines(out) == [f"warning: {line}"]
    assert json.loads((tmp_path / "cal" / "calibration.json").read_text())["warnings"] == [line]


def _two_steps(first: str, second: str) -> str:
    """CAL with a second step on the same DOF (``second`` its parameter) after ``first``."""
    step2 = ('  <step name="s2">\n    <dofs>knee</dofs>\n    ' + second + "\n  </step>\n  <trial name=\"t1\">")
    return CAL.replace(PARAMETER, first).replace('  <trial name="t1">', step2, 1)


def test_relative_ranges_compounding_over_steps_beyond_the_model_range_is_exit_2(tmp_path):
    """Each step starts from the previous one's result, so relative factors multiply: c1 x [0.5, 1.6]
    twice reaches -1.28 (the model refuses c1 <= -1) although each step alone stays inside."""
    setup_in(tmp_path)
    c1 = _param("c1", "relative", 0.5, 1.6, "single")
    text = _two_steps(c1, c1)
    (tmp_path / "cal.xml").write_text(text)
    rows = text.splitlines()
    line = len(rows) - rows[::-1].index("    " + c1)  # the second step's parameter
    error_text(*invoke("calibrate", tmp_path / "cal.xml"),
               f"cal.xml:{line}: <relative>: c1: this step's factors apply to the values calibrated in step 's1', "
               "so the ranges multiply and the values can reach", "flexor [-1.28, -0.125]",
               "outside the admissible (-1, 0); narrow the ranges or give this step an <absolute> range")
    assert not (tmp_path / "cal").exists()
    # an absolute first step, then a relative one on its values: the same check
    text = _two_steps(_param("c1", "absolute", -0.9, -0.2, "single"), _param("c1", "relative", 0.5, 1.2, "single"))
    (tmp_path / "cal.xml").write_text(text)
    error_text(*invoke("calibrate", tmp_path / "cal.xml"), "c1: this step's factors apply to the values calibrated "
               "in step 's1'", "[-1.08, -0.1]")


def test_relative_ranges_compounding_inside_the_model_range_is_a_warning(tmp_path):
    setup_in(tmp_path)
    s = _param("strengthCoefficient", "relative", 0.8, 1.25)
    (tmp_path / "cal.xml").write_text(_two_steps(s, s))
    code, out = invoke("calibrate", tmp_path / "cal.xml")
    assert code == 0, out
    assert ("parameter strengthCoefficient: step 's2''s relative range applies to the values calibrated in step "
            "'s1', so the ranges multiply" in out), out
    assert "0.64-1.562 of the model's value" in out, out


def _three_steps(first: str, second: str, third: str) -> str:
    """CAL with three steps on the same DOF (``first``, ``second``, ``third`` their parameters)."""
    steps = "".join(f'  <step name="s{k}">\n    <dofs>knee</dofs>\n    {p}\n  </step>\n'
                    for k, p in ((2, second), (3, third)))
    return CAL.replace(PARAMETER, first).replace('  <trial name="t1">', steps + '  <trial name="t1">', 1)


def test_an_absolute_step_resets_the_compounding_of_relative_ranges(tmp_path):
    """relative, absolute, relative: the third step's factors apply to the absolute step's values
    only; the warning (and the exit-2 message) named the first step as well."""
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup_in(tmp_path)
    s = _param("strengthCoefficient", "relative", 0.8, 1.25)
    (tmp_path / "cal.xml").write_text(_three_steps(s, _param("strengthCoefficient", "absolute", 0.5, 2), s))
    out = "\n".join(read_calibration_setup(tmp_path / "cal.xml").warnings)
    assert ("parameter strengthCoefficient: step 's3''s relative range applies to the values calibrated in step "
            "'s2', so the ranges multiply (flexor: 0.4-2.5 of the model's value)" in out), out
    c1 = _param("c1", "relative", 0.5, 1.6, "single")
    (tmp_path / "cal.xml").write_text(_three_steps(c1, _param("c1", "absolute", -0.9, -0.2, "single"), c1))
    error_text(*invoke("calibrate", tmp_path / "cal.xml"),
               "c1: this step's factors apply to the values calibrated in step 's2', so the ranges multiply")


def test_compounding_warning_span_of_a_negative_parameter_is_ordered(tmp_path):
    """c1 < 0: the compound values' ends divided by the model's value swap; the span printed was
    '1.562-0.64 of the model's value'."""
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup_in(tmp_path)
    c1 = _param("c1", "relative", 0.8, 1.25, "single")
    (tmp_path / "cal.xml").write_text(_two_steps(c1, c1))
    out = "\n".join(read_calibration_setup(tmp_path / "cal.xml").warnings)
    assert "0.64-1.562 of the model's value" in out, out
