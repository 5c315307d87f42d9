<?xml version="1.0" encoding="UTF-8"?>
<!-- Held-out validation of setups/calibrate_ceinms_testdata.xml: the nmsctl-calibrated subject
     on the three trials it did not see (FastWalking1: same task; Running1, SideStep1: other
     tasks). Run the calibration first. -->
<nmsctlRun version="1">
  <model>../results/calibrate_ceinms_testdata/subject_nmsctl_calibrated.xml</model>
  <tendon>stiff</tendon>
  <activation>exponential</activation>
  <dofs>R_knee_fe R_ankle_fe</dofs>
  <resultsDirectory>../results/ceinms_testdata_heldout</resultsDirectory>
  <trial name="FastWalking1">
    <excitations file="../../shared/data/gait-ceinms-testdata/FastWalking1/emg.txt"><mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/></excitations>
    <mtuLengths file="../../shared/data/gait-ceinms-testdata/FastWalking1/lmt.txt"/>
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/FastWalking1/R_ankle_feTorque.txt"/>
  </trial>
  <trial name="Running1">
    <excitations file="../../shared/data/gait-ceinms-testdata/Running1/emg.txt"><mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/></excitations>
    <mtuLengths file="../../shared/data/gait-ceinms-testdata/Running1/lmt.txt"/>
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/Running1/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/Running1/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/Running1/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/Running1/R_ankle_feTorque.txt"/>
  </trial>
  <trial name="SideStep1">
    <excitations file="../../shared/data/gait-ceinms-testdata/SideStep1/emg.txt"><mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/></excitations>
    <mtuLengths file="../../shared/data/gait-ceinms-testdata/SideStep1/lmt.txt"/>
    <momentArms dof="R_knee_fe" file="../../shared/data/gait-ceinms-testdata/SideStep1/R_knee_feMa.txt"/>
    <momentArms dof="R_ankle_fe" file="../../shared/data/gait-ceinms-testdata/SideStep1/R_ankle_feMa.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/SideStep1/R_knee_feTorque.txt"/>
    <jointMoments file="../../shared/data/gait-ceinms-testdata/SideStep1/R_ankle_feTorque.txt"/>
  </trial>
</nmsctlRun>
