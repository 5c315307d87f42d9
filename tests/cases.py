"""Shared test cases: setups, models and command helpers that several test modules use.

Kept here (not in one test module imported by another) so that every test module can live in
the folder of its subject.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import click
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import REPO

from nmsctl.cli.common import configure_logging
from nmsctl.cli.decompose import decompose


def openhdemg_testfile():
    """Path of openhdemg's OTBiolab+ test recording, located without importing openhdemg."""
    spec = importlib.util.find_spec("openhdemg")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("openhdemg (test extra) is not installed: pip install --no-deps openhdemg==0.1.2")
    path = Path(list(spec.submodule_search_locations)[0]) / "library" / "decomposed_test_files" / "otb_testfile.mat"
    if not path.is_file():
        pytest.skip(f"openhdemg test file not found at {path}")
    return path


def decompose_cli():
    # what nmsctl.cli.main does for every subcommand (the lead registers 'decompose' there)
    @click.group()
    @click.option("-v", "--verbose", count=True)
    @click.pass_context
    def cli(ctx, verbose):
        ctx.obj = {"verbosity": verbose}
        configure_logging(verbose)

    cli.add_command(decompose)
    return cli


def run_decompose(*args):
    return CliRunner().invoke(decompose_cli(), ["decompose", *map(str, args)])


def cli_group():
    """The nmsctl CLI with the import commands (registered in main, or added here if not yet)."""
    from nmsctl.cli.importing import import_ceinms_rt
    from nmsctl.cli.importing import import_osim as import_osim_cmd
    from nmsctl.cli.main import cli

    if "import-osim" in cli.commands:
        return cli

    @click.group()
    @click.pass_context
    def group(ctx):
        ctx.obj = {"verbosity": 0}

    group.add_command(import_osim_cmd)
    group.add_command(import_ceinms_rt)
    return group


MINI_OSIM = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <Model name="mini">
    <BodySet><objects>
      <Body name="thigh"/><Body name="shank"/>
    </objects></BodySet>
    <JointSet><objects>
      <PinJoint name="hip">
        <socket_parent_frame>ground_offset</socket_parent_frame>
        <socket_child_frame>thigh_offset</socket_child_frame>
        <coordinates><Coordinate name="hip_q"><default_value>0.1</default_value><range>-1 1</range></Coordinate></coordinates>
        <frames>
          <PhysicalOffsetFrame name="ground_offset"><socket_parent>/ground</socket_parent></PhysicalOffsetFrame>
          <PhysicalOffsetFrame name="thigh_offset"><socket_parent>/bodyset/thigh</socket_parent></PhysicalOffsetFrame>
        </frames>
      </PinJoint>
      <PinJoint name="knee">
        <socket_parent_frame>/bodyset/thigh</socket_parent_frame>
        <socket_child_frame>/bodyset/shank</socket_child_frame>
        <coordinates><Coordinate name="knee_q"><range>-2 0</range><locked>false</locked></Coordinate></coordinates>
      </PinJoint>
    </objects></JointSet>
    <ForceSet><objects>
      <DeGrooteFregly2016Muscle name="m1">
        <GeometryPath name="path"><PathPointSet><objects>
          <PathPoint name="p1"><socket_parent_frame>/bodyset/thigh</socket_parent_frame><location>0 0 0</location></PathPoint>
          <PathPoint name="p2"><socket_parent_frame>/bodyset/shank</socket_parent_frame><location>0 -0.1 0</location></PathPoint>
        </objects></PathPointSet></GeometryPath>
        <optimal_fiber_length>0.08</optimal_fiber_length>
        <tendon_strain_at_one_norm_force>0.06</tendon_strain_at_one_norm_force>
      </DeGrooteFregly2016Muscle>
      <DeGrooteFregly2016Muscle name="m2">
        <GeometryPath name="path"><PathPointSet><objects>
          <PathPoint name="p1"><socket_parent_frame>/ground</socket_parent_frame><location>0 0 0</location></PathPoint>
          <PathPoint name="p2"><socket_parent_frame>/bodyset/shank</socket_parent_frame><location>0 -0.1 0</location></PathPoint>
        </objects></PathPointSet></GeometryPath>
        <max_isometric_force>{force}</max_isometric_force>
      </DeGrooteFregly2016Muscle>
      <PathActuator name="not_a_muscle"/>
    </objects></ForceSet>
  </Model>
</OpenSimDocument>
"""


class FakePaths:
    """Analytic MTU lengths of the mini model: smooth functions of hip_q and knee_q."""

    def __init__(self, coordinate_names):
        self.coordinate_names = list(coordinate_names)

    def lengths(self, poses):
        poses = np.atleast_2d(poses)
        k = poses[:, self.coordinate_names.index("knee_q")]
        h = poses[:, self.coordinate_names.index("hip_q")] if "hip_q" in self.coordinate_names else 0.1
        m1 = 0.30 + 0.04 * np.sin(k)
        m2 = 0.45 + 0.03 * np.cos(k) * np.cos(0.7 * h) - 0.02 * h
        return np.column_stack([m1, m2])


CAL_VALIDATION = """<?xml version="1.0"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <resultsDirectory>cal</resultsDirectory>
  <optimizer><leastSquares starts="1" maxEvaluations="120" polishEvaluations="0"/></optimizer>
  <validation leaveOneTrialOut="true">
    <trial name="held">
      <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
      <jointAngles file="ik.mot"/><jointMoments file="id.sto"/><timeRange start="0.6" end="1.0"/>
    </trial>
  </validation>
  <uncertainty bootstrap="3" seed="2"/>
  <step name="s1">
    <dofs>knee</dofs>
    <objective><prior weight="0.5"/></objective>
    <parameter name="strengthCoefficient" sharing="single"><absolute lo="0.3" hi="3"/></parameter>
    <parameter name="shapeFactor" sharing="global"><absolute lo="-2.5" hi="-0.1"/></parameter>
  </step>
  <trial name="a">
    <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/><jointMoments file="id.sto"/><timeRange start="0.0" end="0.35"/>
  </trial>
  <trial name="b">
    <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/><jointMoments file="id.sto"/><timeRange start="0.3" end="0.65"/>
  </trial>
</nmsctlCalibration>
"""


CAL_SILENT = """<?xml version="1.0"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <resultsDirectory>cal</resultsDirectory>
  <optimizer>{optimizer}</optimizer>
  <step name="s1">
    <dofs>knee</dofs>
    <parameter name="strengthCoefficient" sharing="single"><absolute lo="0.3" hi="3"/></parameter>
    <parameter name="shapeFactor" sharing="single"><absolute lo="-2.5" hi="-0.1"/></parameter>
    <parameter name="c1" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
  </step>
  <trial name="t1">
    <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/>
    <jointMoments file="id.sto"/>
  </trial>
</nmsctlCalibration>
"""


CAL_SETUP_CHECKS = """<?xml version="1.0"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <resultsDirectory>cal</resultsDirectory>
  <optimizer><leastSquares starts="1" maxEvaluations="20" polishEvaluations="0"/></optimizer>
  <step name="s1">
    <dofs>knee</dofs>
    <objective><fibreLengthBand lower="0.5" upper="1.5" weight="100"/></objective>
    <parameter name="strengthCoefficient" sharing="global"><absolute lo="0.5" hi="2"/></parameter>
  </step>
  <trial name="t1">
    <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/>
    <jointMoments file="id.sto"/>
    <timeRange start="0.1" end="0.9"/>
  </trial>
</nmsctlCalibration>
"""


def setup_copy(src: str, dst: Path, subs=None) -> Path:
    """A copy of a shipped setup with its relative paths made absolute (it lives in tmp)."""
    text = (REPO / "setups" / src).read_text()
    for old, new in (subs or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    dst.write_text(text.replace('"../', f'"{REPO}/').replace(">../", f">{REPO}/"))
    return dst


def walk36_run_setup(dst: Path, results: Path, model: str | None = None) -> Path:
    subs = {"<resultsDirectory>../results/example_walk36<": f"<resultsDirectory>{results}<"}
    if model:
        subs["<model>../models/gait2392_knee_ankle_r.xml</model>"] = f"<model>{model}</model>"
    return setup_copy("example_walk36.xml", dst, subs)


def quick_calibration_setup(dst: Path, results: Path) -> Path:
    """A 4-evaluation calibration on 1 s (seconds, not minutes): it makes a calibrated model."""
    return setup_copy("calibrate_example_walk36.xml", dst, {
        'starts="2" seed="1" maxEvaluations="4000"': 'starts="1" seed="1" maxEvaluations="4"',
        '<timeRange start="6" end="10"/>': '<timeRange start="6" end="7"/>',
        "<resultsDirectory>../results/calibrate_example_walk36<": f"<resultsDirectory>{results}<",
        "<calibratedModel>../results/calibrate_example_walk36/": f"<calibratedModel>{results}/"})


CAL_MODEL = "gait2392_knee_ankle_r_calibrated.xml"


CALIBRATION = """<?xml version="1.0" encoding="UTF-8"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <resultsDirectory>cal</resultsDirectory>
  {calibrated}
  <optimizer><leastSquares starts="1" maxEvaluations="40" polishEvaluations="0"/></optimizer>
  <step name="s"><dofs>knee</dofs>
    <parameter name="strengthCoefficient" sharing="global"><absolute lo="0.5" hi="2"/></parameter>
  </step>
  <trial name="t1">
    <excitations file="emg.sto" type="envelope">
      <mtu name="extensor"><channel weight="1">ext</channel></mtu>
    </excitations>
    <jointAngles file="ik.mot"/>
    <jointMoments file="id.sto"/>
    <timeRange start="0.1" end="0.9"/>
  </trial>
</nmsctlCalibration>
"""


def write_calibration(setup: Path, calibrated: str = "") -> Path:
    cal = setup.parent / "calibrate.xml"
    cal.write_text(CALIBRATION.format(calibrated=calibrated))
    return cal
