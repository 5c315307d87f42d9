<?xml version="1.0" encoding="UTF-8"?>
<!-- Calibrate CEINMS' uncalibrated test subject on two of CEINMS' test trials (fast walking and
     cross-over cutting), knee and ankle, with CEINMS' parameter set and ranges
     (config/calibration.xml): c1, c2, shape factor and tendon slack length per MTU, strength
     per muscle group, plus the electromechanical delay per MTU. Held-out trials: setups/ceinms_testdata_heldout.xml.
     nmsctl calibrate setups/calibrate_ceinms_testdata.xml -->
<nmsctlCalibration version="1">
  <model>../../shared/data/gait-ceinms-testdata/config/subject.xml</model>
  <tendon>stiff</tendon>
  <activation>exponential</activation>
  <resultsDirectory>../results/calibrate_ceinms_testdata</resultsDirectory>
  <calibratedModel>subject_nmsctl_calibrated.xml</calibratedModel>
  <optimizer><leastSquares starts="6" seed="1" maxEvaluations="8000" polishEvaluations="0"/></optimizer>
  <step name="knee_ankle">
    <dofs>R_knee_fe R_ankle_fe</dofs>
    <objective><fibreLengthBand lower="0.5" upper="1.5" weight="100"/></objective>
    <parameter name="c1" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="c2" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="shapeFactor" sharing="single"><absolute lo="-2.999" hi="-0.001"/></parameter>
    <!-- beyond CEINMS (which ignores it): the electromechanical delay, per MTU -->
    <parameter name="emDelay" sharing="single"><absolute lo="0.0" hi="0.08"/></parameter>
    <parameter name="tendonSlackLength" sharing="single"><relative lo="0.85" hi="1.15"/></parameter>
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
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking/R_ankle_feTorque.txt"/>
  </trial>
  <trial name="CrossOvers1">
    <excitations file="../../shared/data/gait-ceinms-testdata/CrossOvers1/emg.txt"><mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/></excitations>
    <mtuLengths file="../../shared/data/gait-ceinms-testdata/CrossOvers1/lmt.txt"/>
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/CrossOvers1/R_ankle_feTorque.txt"/>
  </trial>
</nmsctlCalibration>
