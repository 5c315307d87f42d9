<?xml version="1.0" encoding="UTF-8"?>
<!-- The calibration CEINMS 0.9 ran in ../shared/data/ceinms09-reference (CrossOvers1 only; hip aa,
     hip fe, knee and ankle; CEINMS' ranges), done by nmsctl with its cross-validated defaults
     (c1, c2, shape factor per strength group, tendon slack length per MTU, 11 strength groups:
     78 parameters; prior weight 1), with the other four trials held out (<validation>) and a
     bootstrap band (one calibration trial: over multi-start solutions).
     benchmarks/bench_calibrate.py times it against CEINMS 0.9's 80 s.
       nmsctl calibrate setups/calibrate_ceinms_testdata_crossovers1.xml -->
<nmsctlCalibration version="1">
  <model>../../shared/data/gait-ceinms-testdata/config/subject.xml</model>
  <tendon>stiff</tendon>
  <activation>exponential</activation>
  <resultsDirectory>../results/calibrate_ceinms_testdata_crossovers1</resultsDirectory>
  <calibratedModel>../results/calibrate_ceinms_testdata_crossovers1/subject_nmsctl_calibrated.xml</calibratedModel>
  <optimizer><leastSquares starts="3" seed="1" maxEvaluations="6000" polishEvaluations="0"/></optimizer>
  <uncertainty bootstrap="10" seed="0"/>
  <validation>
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
  </validation>
  <step name="all_dofs">
    <dofs>R_hip_aa R_hip_fe R_knee_fe R_ankle_fe</dofs>
    <objective>
      <fibreLengthBand lower="0.5" upper="1.5" weight="100"/>
      <prior weight="1"/>
    </objective>
    <parameter name="c1" sharing="groups">
      <group>addbrev_r addlong_r addmag1_r addmag2_r addmag3_r</group>
      <group>bicfemlh_r semimem_r semiten_r sar_r</group>
      <group>bicfemsh_r</group>
      <group>gaslat_r gasmed_r</group>
      <group>gmax1_r gmax2_r gmax3_r</group>
      <group>gmed1_r gmed2_r gmed3_r gmin1_r gmin2_r gmin3_r</group>
      <group>gra_r recfem_r tfl_r</group>
      <group>illiacus_r psoas_r</group>
      <group>perbrev_r perlong_r perter_r tibant_r</group>
      <group>sol_r</group>
      <group>vasint_r vaslat_r vasmed_r</group>
      <absolute lo="-0.95" hi="-0.05"/>
    </parameter>
    <parameter name="c2" sharing="groups">
      <group>addbrev_r addlong_r addmag1_r addmag2_r addmag3_r</group>
      <group>bicfemlh_r semimem_r semiten_r sar_r</group>
      <group>bicfemsh_r</group>
      <group>gaslat_r gasmed_r</group>
      <group>gmax1_r gmax2_r gmax3_r</group>
      <group>gmed1_r gmed2_r gmed3_r gmin1_r gmin2_r gmin3_r</group>
      <group>gra_r recfem_r tfl_r</group>
      <group>illiacus_r psoas_r</group>
      <group>perbrev_r perlong_r perter_r tibant_r</group>
      <group>sol_r</group>
      <group>vasint_r vaslat_r vasmed_r</group>
      <absolute lo="-0.95" hi="-0.05"/>
    </parameter>
    <parameter name="shapeFactor" sharing="groups">
      <group>addbrev_r addlong_r addmag1_r addmag2_r addmag3_r</group>
      <group>bicfemlh_r semimem_r semiten_r sar_r</group>
      <group>bicfemsh_r</group>
      <group>gaslat_r gasmed_r</group>
      <group>gmax1_r gmax2_r gmax3_r</group>
      <group>gmed1_r gmed2_r gmed3_r gmin1_r gmin2_r gmin3_r</group>
      <group>gra_r recfem_r tfl_r</group>
      <group>illiacus_r psoas_r</group>
      <group>perbrev_r perlong_r perter_r tibant_r</group>
      <group>sol_r</group>
      <group>vasint_r vaslat_r vasmed_r</group>
      <absolute lo="-2.999" hi="-0.001"/>
    </parameter>
    <parameter name="tendonSlackLength" sharing="single"><relative lo="0.85" hi="1.15"/></parameter>
    <parameter name="strengthCoefficient" sharing="groups">
      <group>addbrev_r addlong_r addmag1_r addmag2_r addmag3_r</group>
      <group>bicfemlh_r semimem_r semiten_r sar_r</group>
      <group>bicfemsh_r</group>
      <group>gaslat_r gasmed_r</group>
      <group>gmax1_r gmax2_r gmax3_r</group>
      <group>gmed1_r gmed2_r gmed3_r gmin1_r gmin2_r gmin3_r</group>
      <group>gra_r recfem_r tfl_r</group>
      <group>illiacus_r psoas_r</group>
      <group>perbrev_r perlong_r perter_r tibant_r</group>
      <group>sol_r</group>
      <group>vasint_r vaslat_r vasmed_r</group>
      <absolute lo="0.5" hi="2.5"/>
    </parameter>
  </step>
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
</nmsctlCalibration>
