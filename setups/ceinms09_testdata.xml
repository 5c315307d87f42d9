<?xml version="1.0" encoding="UTF-8"?>
<!-- CEINMS 0.9 compatibility: reproduces the outputs of the CEINMS 0.9 binary in
     ../shared/data/ceinms09-reference/out_ref2015 (open loop, stiff tendon, exponential activation,
     the shipped 2015 calibrated subject) on CEINMS' five test trials. <compatibility>ceinms09</compatibility> updates the twitch
     filter once per kinematic frame as 0.9 does and takes 0.9's fibre velocity (FMM spline,
     normalised by l0 vmax); see docs/setup-reference.md. Subject file: the 0.9 copy with
     unit="deg" pennation angles. Reproduce: nmsctl run setups/ceinms09_testdata.xml -->
<nmsctlRun version="1">
  <description>CEINMS 0.9 compatibility, the shipped 2015 calibrated subject, all five trials, four DOFs.</description>
  <model>../../shared/data/ceinms09-reference/config/subject_calibrated_2015_0.9.xml</model>
  <tendon>stiff</tendon>
  <activation>exponential</activation>
  <compatibility>ceinms09</compatibility>
  <resultsDirectory>../results/ceinms09_testdata</resultsDirectory>
  <trial name="FastWalking">
    <excitations file="../../shared/data/gait-ceinms-testdata/FastWalking/emg.txt" type="envelope">
      <mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/>
    </excitations>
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
    <excitations file="../../shared/data/gait-ceinms-testdata/FastWalking1/emg.txt" type="envelope">
      <mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/>
    </excitations>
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
    <excitations file="../../shared/data/gait-ceinms-testdata/CrossOvers1/emg.txt" type="envelope">
      <mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/>
    </excitations>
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
    <excitations file="../../shared/data/gait-ceinms-testdata/Running1/emg.txt" type="envelope">
      <mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/>
    </excitations>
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
    <excitations file="../../shared/data/gait-ceinms-testdata/SideStep1/emg.txt" type="envelope">
      <mapping file="../../shared/data/gait-ceinms-testdata/config/excitation_generator_16to34.xml"/>
    </excitations>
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
</nmsctlRun>
