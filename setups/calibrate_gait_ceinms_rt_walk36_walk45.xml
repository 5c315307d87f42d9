<?xml version="1.0" encoding="UTF-8"?>
<!-- Cross-validated calibration of the model imported from gait2392.osim on walk36 and walk45
     (10 s of each, 8-18 s: about 9 gait cycles), knee and ankle (the imported model has no hip
     DOF): leave-one-trial-out calibrates on walk36 and predicts walk45 and the other way round;
     the final model is calibrated on both. Same parameters as calibrate_gait_ceinms_rt_walk36.xml
     without the electromechanical delay, plus a prior toward the imported values, and each EMG
     envelope's floor (5th percentile) removed: these envelopes never fall to zero (soleus stays
     at a third of its stance peak in swing), and leave-one-trial-out says removing the floor
     lifts walk45's held-out ankle R2 from 0.24 to 0.89 (README "Calibration that generalises").
       nmsctl calibrate setups/calibrate_gait_ceinms_rt_walk36_walk45.xml -->
<nmsctlCalibration version="1">
  <model>../models/gait2392_knee_ankle_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <resultsDirectory>../results/calibrate_gait_ceinms_rt_walk36_walk45</resultsDirectory>
  <calibratedModel>../results/calibrate_gait_ceinms_rt_walk36_walk45/gait2392_knee_ankle_r_calibrated.xml</calibratedModel>
  <optimizer><leastSquares starts="3" seed="1" maxEvaluations="3000" polishEvaluations="0"/></optimizer>
  <validation leaveOneTrialOut="true"/>
  <step name="knee_ankle">
    <dofs>knee_angle_r ankle_angle_r</dofs>
    <objective><fibreLengthBand lower="0.5" upper="1.5" weight="100"/><prior weight="1"/></objective>
    <parameter name="c1" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="c2" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="shapeFactor" sharing="single"><absolute lo="-2.999" hi="-0.001"/></parameter>
    <parameter name="tendonSlackLength" sharing="single"><relative lo="0.85" hi="1.15"/></parameter>
    <parameter name="strengthCoefficient" sharing="groups">
      <group>soleus_r</group>
      <group>med_gas_r lat_gas_r</group>
      <group>tib_ant_r</group>
      <group>vas_med_r vas_int_r vas_lat_r</group>
      <group>rect_fem_r</group>
      <group>bifemlh_r semimem_r bifemsh_r</group>
      <absolute lo="0.5" hi="2.5"/>
    </parameter>
  </step>
  <trial name="walk36">
    <excitations file="../../shared/data/gait-ceinms-rt/walk36/emgFilt.sto" type="envelope" baselinePercentile="5">
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../../shared/data/gait-ceinms-rt/walk36/ik.sto"/>
    <jointMoments file="../../shared/data/gait-ceinms-rt/walk36/id.sto"/>
    <timeRange start="8" end="18"/>
  </trial>
  <trial name="walk45">
    <excitations file="../../shared/data/gait-ceinms-rt/walk45/emgFilt.sto" type="envelope" baselinePercentile="5">
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../../shared/data/gait-ceinms-rt/walk45/ik.sto"/>
    <jointMoments file="../../shared/data/gait-ceinms-rt/walk45/id.sto"/>
    <timeRange start="8" end="18"/>
  </trial>
</nmsctlCalibration>
