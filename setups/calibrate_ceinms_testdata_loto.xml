<?xml version="1.0" encoding="UTF-8"?>
<!-- The cross-validated default calibration of CEINMS' uncalibrated test subject: all five of
     CEINMS' test trials at once, knee and ankle, an elastic tendon, CEINMS' parameters and ranges
     but c1, c2 down to -0.995 (c1, c2, shape factor, tendon slack length per MTU, strength per muscle group; no
     electromechanical delay), one maximum contraction velocity (5-20 l0/s) and one damping
     coefficient (0-0.1) shared by all MTUs, the force-velocity curve's deviation from 1 halved,
     a prior toward the uncalibrated values (weight 10), three
     least-squares starts, 6,000 evaluations; leave-one-trial-out cross-validation reports each
     trial predicted by a calibration on the other four. These choices won leave-one-trial-out
     comparisons (20 stiff-tendon variants, then 9 on the tendon, the activation form, the prior
     and the fibre length, then the c1/c2 range, then the velocity scale, then the force-velocity curve; README "Calibration that
     generalises", studies/loto_variants.py); the
     stiff tendon with prior 1 (the first default) predicted the knee and the ankle worse
     (0.450 vs 0.641 and 0.763 vs 0.822 over the five trials).
     calibrate_ceinms_testdata_alldofs.xml is the same on all four DOFs with a stiff tendon.
       nmsctl calibrate setups/calibrate_ceinms_testdata_loto.xml -->
<nmsctlCalibration version="1">
  <model>../../shared/data/gait-ceinms-testdata/config/subject.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <!-- half of the force-velocity curve's deviation from 1 (round 8): with the full curve the
       predicted moments lead the recorded ones (the force follows the fibre velocity), on these
       trials and on walk36/walk45 alike (studies/knee_lead_diagnosis.py); halving it predicted the
       held-out trials better (score 0.668 -> 0.731) -->
  <forceVelocityScale>0.5</forceVelocityScale>
  <resultsDirectory>../results/calibrate_ceinms_testdata_loto</resultsDirectory>
  <calibratedModel>../results/calibrate_ceinms_testdata_loto/subject_nmsctl_calibrated.xml</calibratedModel>
  <optimizer><leastSquares starts="3" seed="1" maxEvaluations="6000" polishEvaluations="0"/></optimizer>
  <validation leaveOneTrialOut="true"/>
  <step name="knee_ankle">
    <dofs>R_knee_fe R_ankle_fe</dofs>
    <objective>
      <fibreLengthBand lower="0.5" upper="1.5" weight="100"/>
      <prior weight="10"/>
    </objective>
    <!-- c1, c2 down to -0.995, not CEINMS' test range -0.95: the uncalibrated subject starts at
         -0.99 to -0.995 for many MTUs and the 2015 calibrated subject reaches -0.995; at these
         trials' 2 kHz excitation rate -0.95 is a 10 ms pole, -0.995 a 100 ms one (round 6) -->
    <parameter name="c1" sharing="single"><absolute lo="-0.995" hi="-0.05"/></parameter>
    <parameter name="c2" sharing="single"><absolute lo="-0.995" hi="-0.05"/></parameter>
    <parameter name="shapeFactor" sharing="single"><absolute lo="-2.999" hi="-0.001"/></parameter>
    <parameter name="tendonSlackLength" sharing="single"><relative lo="0.85" hi="1.15"/></parameter>
    <!-- one maximum contraction velocity and one damping coefficient for all MTUs (round 7): the
         held-out knee moment led the recorded one through the velocity-dependent force
         (studies/knee_lead_diagnosis.py); calibrating the velocity scale within 5-20 l0/s
         predicted better than CEINMS' fixed 10 l0/s and 0.1 -->
    <parameter name="maxContractionVelocity" sharing="global"><absolute lo="5" hi="20"/></parameter>
    <parameter name="damping" sharing="global"><absolute lo="0" hi="0.1"/></parameter>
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
