<?xml version="1.0" encoding="UTF-8"?>
<!-- CEINMS' own test trials with CEINMS' calibrated subject in CEINMS' hybrid mode, read from its
     execution file as it is (config/execution_hybrid.xml: alpha 1, beta 2, gamma 3; 32 tracked MTUs,
     psoas_r and illiacus_r synthesised). nmsctl solves each frame with its own solver instead of
     CEINMS' annealer and uses a squared tracking term (see nmsctl/closedloop.py).
     Reproduce: nmsctl run setups/ceinms_testdata_hybrid.xml -->
<nmsctlRun version="1">
  <description>CEINMS test data, calibrated subject, all five trials, four DOFs.</description>
  <model>../../shared/data/gait-ceinms-testdata/config/subject_calibrated.xml</model>
  <tendon>stiff</tendon>
  <activation>exponential</activation>
  <resultsDirectory>../results/ceinms_testdata_hybrid</resultsDirectory>
  <mode file="../../shared/data/gait-ceinms-testdata/config/execution_hybrid.xml"/>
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
