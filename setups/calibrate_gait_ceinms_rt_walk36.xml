<?xml version="1.0" encoding="UTF-8"?>
<!-- Calibrate the model imported from gait2392.osim on 4 s of walk36 (8-12 s, the window
     CEINMS-RT used), knee and ankle: c1, c2, shape factor, tendon slack length and EMD per MTU,
     strength per muscle group. Validate on walk45 (never seen):
       nmsctl calibrate setups/calibrate_gait_ceinms_rt_walk36.xml
       nmsctl run setups/gait_ceinms_rt_walk45_heldout.xml -->
<nmsctlCalibration version="1">
  <model>../models/gait2392_knee_ankle_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <resultsDirectory>../results/calibrate_gait_ceinms_rt_walk36</resultsDirectory>
  <calibratedModel>gait2392_knee_ankle_r_calibrated.xml</calibratedModel>
  <optimizer><leastSquares starts="4" seed="1" maxEvaluations="9000" polishEvaluations="8000"/></optimizer>
  <step name="knee_ankle">
    <dofs>knee_angle_r ankle_angle_r</dofs>
    <objective><fibreLengthBand lower="0.5" upper="1.5" weight="100"/></objective>
    <parameter name="c1" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="c2" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="shapeFactor" sharing="single"><absolute lo="-2.999" hi="-0.001"/></parameter>
    <parameter name="tendonSlackLength" sharing="single"><relative lo="0.85" hi="1.15"/></parameter>
    <parameter name="emDelay" sharing="single"><absolute lo="0.0" hi="0.08"/></parameter>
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
    <excitations file="../../shared/data/gait-ceinms-rt/walk36/emgFilt.sto" type="envelope">
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../../shared/data/gait-ceinms-rt/walk36/ik.sto"/>
    <jointMoments file="../../shared/data/gait-ceinms-rt/walk36/id.sto"/>
    <timeRange start="8" end="12"/>
  </trial>
</nmsctlCalibration>
