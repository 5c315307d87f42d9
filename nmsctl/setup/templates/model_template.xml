<?xml version="1.0" encoding="UTF-8"?>
<!-- nmsctl subject model (printed by: nmsctl run with option print-model-template).
     SI units; pennationAngle in degrees unless unit="rad"; B-spline grids in radians unless
     unit="deg". Child order is free. -->
<nmsctlModel name="subject01" version="1">
  <description>Who, which geometry source, which parameter source.</description>
  <provenance>
    <item key="source">how this file was made</item>
  </provenance>

  <!-- Values used by every MTU that does not give its own. -->
  <defaults>
    <curveSet>ceinms</curveSet>            <!-- ceinms (CEINMS' point lists) | deGrooteFregly2016 | thelen2003 -->
    <!-- analytic sets take their published parameters unless given, e.g. for thelen2003:
    <curveParameters><FmaxTendonStrain>0.033</FmaxTendonStrain></curveParameters> -->
    <activation>exponential</activation>   <!-- exponential | piecewise -->
    <emDelay>0</emDelay>                   <!-- electromechanical delay d, s (the reference default) -->
    <percentageChange>0.15</percentageChange>  <!-- l0(a) = l0 (gamma (1 - a) + 1) -->
    <damping>0.1</damping>                 <!-- fibre damping, x normalised velocity -->
    <maxContractionVelocity>10</maxContractionVelocity>  <!-- optimal lengths / s -->
    <!-- Override any curve with a point list (cubic spline through the points, FMM ends):
    <curve name="tendonForceStrain"><x>0 0.01 0.02 0.033</x><y>0 0.1 0.4 1</y></curve> -->
  </defaults>

  <mtuSet>
    <mtu name="tib_ant_r">
      <c1>-0.5</c1> <c2>-0.5</c2>          <!-- Eq. 1 twitch filter, -1 < c < 0 -->
      <shapeFactor>-1.0</shapeFactor>      <!-- Eq. 2 A -->
      <optimalFibreLength>0.098</optimalFibreLength>   <!-- m -->
      <pennationAngle unit="deg">5</pennationAngle>    <!-- at optimal fibre length -->
      <tendonSlackLength>0.223</tendonSlackLength>     <!-- m -->
      <maxIsometricForce>905</maxIsometricForce>       <!-- N -->
      <strengthCoefficient>1</strengthCoefficient>     <!-- scales maxIsometricForce -->
      <!-- optional per-MTU: maxContractionVelocity, emDelay, damping, percentageChange -->
    </mtu>
  </mtuSet>

  <dofSet>
    <dof name="ankle_angle_r"><mtus>tib_ant_r</mtus></dof>
  </dofSet>

  <!-- MTU kinematics: tensor-product uniform cubic B-splines of 1-4 joint angles.
       n nodes per DOF -> (n + 2) coefficients per dimension, flattened in C order (first grid
       slowest). Moment arm r = -dL/dtheta from the same spline. -->
  <kinematics>
    <bsplines>
      <grid dof="ankle_angle_r" min="-0.7" max="0.53" nodes="3"/>
      <mtu name="tib_ant_r">0.30 0.305 0.31 0.315 0.32</mtu>
    </bsplines>
  </kinematics>
</nmsctlModel>
