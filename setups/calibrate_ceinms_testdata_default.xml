<?xml version="1.0" encoding="UTF-8"?>
<!-- The recommended calibration of CEINMS' uncalibrated test subject (issue 22): all five shared
     trials (fast walking x2, cross-over, running, side-step), knee and ankle, an elastic tendon,
     the force-velocity curve's deviation from 1 halved, and ONLY the strength of the seven muscle
     groups calibrated (7 parameters, prior 10 toward 1); every other parameter keeps the subject's
     values. Chosen by nested cross-validation (studies/nested_cv_calibration.py, docs/calibration.md):
     leave-one-task-out outer folds, the choice made in inner folds, the simplest candidate within
     one standard error of the best and none that loses a task by more than 0.1 R2 to this
     strength-only baseline. Of 16 candidates (up to 81 parameters, the previous default
     calibrate_ceinms_testdata_loto.xml among them) the rule chose the uncalibrated subject with the
     halved force-velocity curve (U; no calibration at all); among the candidates that calibrate
     anything it chose this one (S), within one standard error of U. Every richer candidate lost a
     task it had not seen (mostly the walks' knee or ankle) by more than 0.1. Leave-one-trial-out
     cross-validation reports each trial predicted by a calibration on the other four.
     On synthetic data a strength-only calibration recovers its parameters (exactly without noise);
     every richer family fitted noise-free moments to R2 0.99 with parameters far from the truth.
     Plausibility: the uncalibrated subject's fibres leave 0.6-1.4 l0 before any calibration
     (biceps femoris long head from 0.0 l0, peroneus brevis up to 1.7 l0 with 2 F_iso of passive
     force: its tendon slack lengths do not match these MTU lengths), so the fibre-range and
     passive-force warnings of this calibration are the subject's, which a strength-only
     calibration does not change; two strengths (hamstrings; peronei + tibialis anterior) end at
     their upper bound 2.5 (docs/calibration.md).
       nmsctl calibrate setups/calibrate_ceinms_testdata_default.xml -->
<nmsctlCalibration version="1">
  <model>../../shared/data/gait-ceinms-testdata/config/subject.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <!-- half of the force-velocity curve's deviation from 1 (chosen in round 8 of the earlier
       leave-one-trial-out rounds, docs/calibration.md (the declared rounds); in the nested study the full curve,
       U1, predicted every task worse than the halved one, U) -->
  <forceVelocityScale>0.5</forceVelocityScale>
  <resultsDirectory>../results/calibrate_ceinms_testdata_default</resultsDirectory>
  <calibratedModel>subject_nmsctl_calibrated.xml</calibratedModel>
  <optimizer><leastSquares starts="3" seed="1" maxEvaluations="6000" polishEvaluations="0"/></optimizer>
  <validation leaveOneTrialOut="true"/>
  <step name="knee_ankle">
    <dofs>R_knee_fe R_ankle_fe</dofs>
    <objective>
      <fibreLengthBand lower="0.5" upper="1.5" weight="100"/>
      <prior weight="10"/>
    </objective>
    <parameter name="strengthCoefficient" sharing="groups">
      <group>bicfemlh_r semimem_r semiten_r sar_r</group>
      <group>bicfemsh_r</group>
      <group>gaslat_r gasmed_r</group>
      <group>gra_r recfem_r tfl_r</group>
      <group>perbrev_r perlong_r perter_r tibant_r</group>
      <group>sol_r</group>
      <group>vasint_r vaslat_r vasmed_r</group>
      <absolute lo="0.5" hi="2.5"/>
    </parameter>
  </step>
  <trial name="FastWalking">
    <excitations file="../../shared/data/gait-ceinms-testdata/FastWalking/emg.txt"><mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/></excitations>
    <mtuLengths file="../../shared/data/gait-ceinms-testdata/FastWalking/lmt.txt"/>
    <momentArms dof="R_hip_aa" file="../../shared/data/gait-ceinms-testdata/FastWalking/R_hip_aaMa.txt"/>
    <momentArms dof="R_hip_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking/R_hip_feMa.txt"/>
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking/R_hip_aaTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking/R_hip_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking/R_ankle_feTorque.txt"/>
  </trial>
  <trial name="FastWalking1">
    <excitations file="../../shared/data/gait-ceinms-testdata/FastWalking1/emg.txt"><mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/></excitations>
    <mtuLengths file="../../shared/data/gait-ceinms-testdata/FastWalking1/lmt.txt"/>
    <momentArms dof="R_hip_aa" file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_hip_aaMa.txt"/>
    <momentArms dof="R_hip_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_hip_feMa.txt"/>
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_hip_aaTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_hip_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_ankle_feTorque.txt"/>
  </trial>
  <trial name="CrossOvers1">
    <excitations file="../../shared/data/gait-ceinms-testdata/CrossOvers1/emg.txt"><mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/></excitations>
    <mtuLengths file="../../shared/data/gait-ceinms-testdata/CrossOvers1/lmt.txt"/>
    <momentArms dof="R_hip_aa" file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_hip_aaMa.txt"/>
    <momentArms dof="R_hip_fe" file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_hip_feMa.txt"/>
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_hip_aaTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_hip_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_ankle_feTorque.txt"/>
  </trial>
  <trial name="Running1">
    <excitations file="../../shared/data/gait-ceinms-testdata/Running1/emg.txt"><mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/></excitations>
    <mtuLengths file="../../shared/data/gait-ceinms-testdata/Running1/lmt.txt"/>
    <momentArms dof="R_hip_aa" file="../../shared/data/gait-ceinms-testdata/Running1/R_hip_aaMa.txt"/>
    <momentArms dof="R_hip_fe" file="../../shared/data/gait-ceinms-testdata/Running1/R_hip_feMa.txt"/>
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/Running1/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/Running1/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/Running1/R_hip_aaTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/Running1/R_hip_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/Running1/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/Running1/R_ankle_feTorque.txt"/>
  </trial>
  <trial name="SideStep1">
    <excitations file="../../shared/data/gait-ceinms-testdata/SideStep1/emg.txt"><mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/></excitations>
    <mtuLengths file="../../shared/data/gait-ceinms-testdata/SideStep1/lmt.txt"/>
    <momentArms dof="R_hip_aa" file="../../shared/data/gait-ceinms-testdata/SideStep1/R_hip_aaMa.txt"/>
    <momentArms dof="R_hip_fe" file="../../shared/data/gait-ceinms-testdata/SideStep1/R_hip_feMa.txt"/>
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/SideStep1/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/SideStep1/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/SideStep1/R_hip_aaTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/SideStep1/R_hip_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/SideStep1/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/SideStep1/R_ankle_feTorque.txt"/>
  </trial>
</nmsctlCalibration>
