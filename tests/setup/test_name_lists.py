"""Issue 21, item 5: a name given twice in a list of a setup is an error naming its line.

``<trackedMTUs>soleus_r soleus_r</trackedMTUs>`` in hybrid mode solved soleus twice over (ankle
RMSE 14.3 N*m against 1.1 N*m with the name once), and so did a CEINMS ``trackedMuscles`` list.
One rule for every white-space separated name list of every setup and model (tracked, predicted
MTUs, DOFs, a DOF's MTUs, calibration groups, a mapping's channels, decomposition channels), from
one home (:func:`nmsctl.check.unique_names`): exit 2, file:line, the element, the name, the fix.
"""
from __future__ import annotations

import pytest
from badinput import edit, error_text, invoke, setup_in

from nmsctl.errors import InputError, Issue

EXECUTION = """<?xml version="1.0" encoding="UTF-8"?>
<execution>
  <NMSmodel>
    <type>
      <hybrid>
        <alpha>1</alpha>
        <beta>2</beta>
        <gamma>3</gamma>
        <trackedMuscles>{tracked}</trackedMuscles>
        <predictedMuscles>{predicted}</predictedMuscles>
      </hybrid>
    </type>
  </NMSmodel>
</execution>
"""

MAPPING = """<?xml version="1.0" encoding="UTF-8"?>
<emgGenerator>
  <mapping>
    <emg id="flexor" operation="mean">{channels}</emg>
  </mapping>
</emgGenerator>
"""

CAL = """<?xml version="1.0"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <resultsDirectory>cal</resultsDirectory>
  <step name="s1">
    <dofs>knee</dofs>
    <parameter name="strengthCoefficient" sharing="groups"><absolute lo="0.3" hi="3"/>
      <group>{group}</group>
    </parameter>
  </step>
  <trial name="t1">
    <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/>
    <jointMoments file="id.sto"/>
  </trial>
</nmsctlCalibration>
"""


def _mode(d, inner, attrs='type="hybrid"'):
    edit(d / "run.xml", "  <trial name=", f"  <mode {attrs}>{inner}</mode>\n  <trial name=")


def _execution(d, tracked="extensor", predicted="flexor"):
    (d / "exe.xml").write_text(EXECUTION.format(tracked=tracked, predicted=predicted))
    edit(d / "run.xml", "<tendon>elastic</tendon>", "<tendon>stiff</tendon>")
    _mode(d, "", 'file="exe.xml"')


def _mapping(d, channels):
    (d / "map.xml").write_text(MAPPING.format(channels=channels))
    edit(d / "run.xml", '<excitations file="emg.sto" type="envelope">',
         '<excitations file="emg.sto" type="envelope"><mapping file="map.xml"/>')


RUN_CASES = [
    ("tracked-mtus", lambda d: _mode(d, "<trackedMTUs>extensor extensor</trackedMTUs>"),
     ["run.xml:7: <trackedMTUs>: MTU 'extensor' listed twice; list each MTU once"]),
    ("predicted-mtus", lambda d: _mode(d, "<predictedMTUs>flexor  flexor flexor</predictedMTUs>"),
     ["run.xml:7: <predictedMTUs>: MTU 'flexor' listed 3 times; list each MTU once"]),
    ("ceinms-tracked-muscles", lambda d: _execution(d, tracked="extensor extensor"),
     ["exe.xml:9: <trackedMuscles>: MTU 'extensor' listed twice; list each MTU once"]),
    ("ceinms-predicted-muscles", lambda d: _execution(d, tracked="", predicted="flexor flexor"),
     ["exe.xml:10: <predictedMuscles>: MTU 'flexor' listed twice"]),
    ("run-dofs", lambda d: edit(d / "run.xml", "<tendon>", "<dofs>knee knee</dofs><tendon>"),
     ["run.xml:4: <dofs>: DOF 'knee' listed twice; list each DOF once"]),
    ("mapping-mean-channels", lambda d: _mapping(d, "flexor flexor ext"),
     ["map.xml:4: <emg id='flexor'>: channel 'flexor' listed twice; list each channel once"]),
    ("model-dof-mtus", lambda d: edit(d / "model.xml", "<mtus>flexor extensor</mtus>", "<mtus>flexor extensor flexor</mtus>"),
     ["model.xml:", "<dof name='knee'>: MTU 'flexor' listed twice; list each MTU once"]),
    ("two-lists-at-once", lambda d: (_mode(d, "<trackedMTUs>extensor extensor</trackedMTUs>"),
                                     edit(d / "model.xml", "<mtus>flexor extensor</mtus>", "<mtus>flexor flexor extensor</mtus>")),
     ["2 problems found", "<trackedMTUs>: MTU 'extensor' listed twice", "<dof name='knee'>: MTU 'flexor' listed twice"]),
]


@pytest.mark.parametrize("mutate, needles", [c[1:] for c in RUN_CASES], ids=[c[0] for c in RUN_CASES])
@pytest.mark.parametrize("check", [False, True], ids=["run", "check"])
def test_a_name_twice_in_a_list_is_an_error(tmp_path, mutate, needles, check):
    run_xml = setup_in(tmp_path)
    mutate(tmp_path)
    error_text(*invoke("run", run_xml, *(["--check"] if check else [])), *needles)
    assert not (tmp_path / "out").exists()


def test_a_name_twice_in_a_calibration_group_is_an_error(tmp_path):
    setup_in(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL.format(group="extensor flexor extensor"))
    error_text(*invoke("calibrate", tmp_path / "cal.xml"),
               "cal.xml:9: <group>: MTU 'extensor' listed twice; list each MTU once")
    assert not (tmp_path / "cal").exists()


def test_unique_names_is_the_one_rule():
    from nmsctl.check import unique_names

    issues = []
    assert unique_names("a b  a c b a", "MTU", path="s.xml", line=3, element="trackedMTUs", issues=issues) == ["a", "b", "c"]
    assert [str(i) for i in issues] == [str(Issue("s.xml", 3, "trackedMTUs", "MTU 'a' listed 3 times; list each MTU once")),
                                        str(Issue("s.xml", 3, "trackedMTUs", "MTU 'b' listed twice; list each MTU once"))]
    assert unique_names(["x", "y"], "DOF", issues=issues) == ["x", "y"] and len(issues) == 2
    with pytest.raises(InputError, match="DOF 'k' listed twice"):
        unique_names("k k", "DOF")


def test_closed_loop_lists_are_sets_in_the_numerics():
    """Below the setup readers too: a programmatic ModeSpec with a repeated name solves each MTU once."""
    import numpy as np

    from nmsctl.closedloop import resolve_lists
    from nmsctl.model import ModeSpec

    spec = ModeSpec(kind="hybrid")
    spec.tracked, spec.predicted = ["b", "b", "a"], ["c", "c"]
    tracked, predicted = resolve_lists(spec, ["a", "b", "c"], np.ones((5, 3)))
    assert tracked.tolist() == [0, 1] and predicted.tolist() == [2]
