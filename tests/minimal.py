"""A tiny but complete model + trial written into a folder, for setup and CLI tests."""
from __future__ import annotations

from pathlib import Path

import numpy as np

MODEL = """<?xml version="1.0" encoding="UTF-8"?>
<nmsctlModel name="tiny" version="1">
  <defaults>
    <emDelay>0.01</emDelay>
    <damping>0.1</damping>
  </defaults>
  <mtuSet>
    <mtu name="flexor">
      <c1>-0.5</c1>
      <c2>-0.4</c2>
      <shapeFactor>-1.0</shapeFactor>
      <optimalFibreLength>0.1</optimalFibreLength>
      <pennationAngle unit="deg">10</pennationAngle>
      <tendonSlackLength>0.2</tendonSlackLength>
      <maxIsometricForce>1000</maxIsometricForce>
      <strengthCoefficient>1</strengthCoefficient>
    </mtu>
    <mtu name="extensor">
      <c1>-0.6</c1>
      <c2>-0.3</c2>
      <shapeFactor>-0.5</shapeFactor>
      <optimalFibreLength>0.08</optimalFibreLength>
      <pennationAngle unit="deg">5</pennationAngle>
      <tendonSlackLength>0.22</tendonSlackLength>
      <maxIsometricForce>1500</maxIsometricForce>
      <strengthCoefficient>1</strengthCoefficient>
    </mtu>
  </mtuSet>
  <dofSet>
    <dof name="knee"><mtus>flexor extensor</mtus></dof>
  </dofSet>
  <kinematics>
    <bsplines>
      <grid dof="knee" min="-0.5" max="2.0" nodes="3"/>
      <mtu name="flexor">{flexor}</mtu>
      <mtu name="extensor">{extensor}</mtu>
    </bsplines>
  </kinematics>
</nmsctlModel>
"""

RUN = """<?xml version="1.0" encoding="UTF-8"?>
<nmsctlRun version="1">
  <model>model.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <resultsDirectory>out</resultsDirectory>
  <trial name="t1">
    <excitations file="emg.sto" type="envelope">
      <mtu name="extensor"><channel weight="1">ext</channel></mtu>
    </excitations>
    <jointAngles file="ik.mot"/>
    <jointMoments file="id.sto"/>
    <timeRange start="0.1" end="0.9"/>
  </trial>
</nmsctlRun>
"""


def _sto(path: Path, name: str, labels, time, data, in_degrees=False):
    lines = [name, "version=1", f"nRows={len(time)}", f"nColumns={len(labels) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}", "endheader", "\t".join(["time", *labels])]
    for t, row in zip(time, data):
        lines.append("\t".join(repr(float(v)) for v in (t, *row)))
    path.write_text("\n".join(lines) + "\n")


def write_minimal(folder: Path) -> Path:
    """Write model.xml, run.xml and data files into ``folder``; return the run setup path."""
    folder = Path(folder)
    # lengths linear in the angle: flexor shortens with flexion (moment arm +0.03 m), extensor
    # lengthens (-0.04 m); 3 nodes -> 5 coefficients; a linear spline has linear coefficients
    h = 2.5 / 2
    knots = -0.5 + h * np.arange(-1, 4)
    flexor = 0.30 - 0.03 * knots
    extensor = 0.29 + 0.04 * (knots)
    (folder / "model.xml").write_text(MODEL.format(flexor=" ".join(repr(float(v)) for v in flexor),
                                                   extensor=" ".join(repr(float(v)) for v in extensor)))
    (folder / "run.xml").write_text(RUN)
    t_emg = np.arange(0, 1.0 + 1e-9, 0.001)
    flex = 0.2 + 0.2 * np.sin(2 * np.pi * t_emg) ** 2
    ext = 0.1 + 0.3 * np.cos(2 * np.pi * t_emg) ** 2
    _sto(folder / "emg.sto", "emg", ["flexor", "ext"], t_emg, np.column_stack([flex, ext]))
    t = np.arange(0, 1.0 + 1e-9, 0.01)
    _sto(folder / "ik.mot", "ik", ["knee"], t, np.degrees(0.6 + 0.4 * np.sin(2 * np.pi * t))[:, None], in_degrees=True)
    _sto(folder / "id.sto", "id", ["knee_moment"], t, (10 * np.sin(2 * np.pi * t))[:, None])
    return folder / "run.xml"


def write_gait_cycles(folder: Path, n_cycles: int = 5, period: float = 1.0, seed: int = 0) -> Path:
    """Write the minimal model and run setup with a gait-like trial of about ``n_cycles`` cycles.

    The knee angle has a small stance flexion and a large swing flexion per cycle (as the report's
    cycle detector expects), the excitations and the "recorded" moment follow the cycle with a
    per-cycle amplitude drawn from ``seed``; the trial starts and ends inside a cycle, so some
    frames lie outside every complete cycle. Returns the run setup path.
    """
    folder = Path(folder)
    write_minimal(folder)
    rng = np.random.default_rng(seed)
    amp = 1.0 + 0.25 * rng.standard_normal(n_cycles + 2)
    t_end = (n_cycles + 0.6) * period

    def phase(t):
        x = t / period + 0.3  # starts at 30 % of a cycle
        return x - np.floor(x), np.floor(x).astype(int)

    t_emg = np.arange(0, t_end + 1e-9, 0.001)
    ph, k = phase(t_emg)
    flex = 0.1 + 0.3 * amp[k] * np.exp(-((ph - 0.65) / 0.12) ** 2)
    ext = 0.1 + 0.4 * amp[k] * np.exp(-((ph - 0.15) / 0.1) ** 2)
    _sto(folder / "emg.sto", "emg", ["flexor", "ext"], t_emg, np.column_stack([flex, ext]))
    t = np.arange(0, t_end + 1e-9, 0.01)
    ph, k = phase(t)
    knee = 0.15 + 0.2 * np.exp(-((ph - 0.15) / 0.07) ** 2) + 0.9 * np.exp(-((ph - 0.72) / 0.09) ** 2)
    _sto(folder / "ik.mot", "ik", ["knee"], t, np.degrees(knee)[:, None], in_degrees=True)
    moment = amp[k] * (-30 * np.exp(-((ph - 0.15) / 0.1) ** 2) + 12 * np.exp(-((ph - 0.65) / 0.12) ** 2))
    _sto(folder / "id.sto", "id", ["knee_moment"], t, (moment + rng.normal(0, 0.5, t.size))[:, None])
    return folder / "run.xml"
