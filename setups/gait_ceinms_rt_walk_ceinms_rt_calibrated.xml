<?xml version="1.0" encoding="UTF-8"?>
<!-- CEINMS-RT's walking trials with CEINMS-RT's own calibrated subject and its B-spline
     coefficient files (models/ceinms_rt_subject06_calibrated.xml, made by nmsctl import-ceinms-rt;
     the command is in its provenance; EMD 0.1 s as in ceinms_rt_calibration_setup.xml). Stiff
     tendon and exponential activation, as CEINMS-RT's execution setup (ceinms_rt_execution.xml).
     CEINMS-RT calibrated the ankle only; the knee MTUs keep its uncalibrated values.
     Reproduce: nmsctl run setups/gait_ceinms_rt_walk_ceinms_rt_calibrated.xml -->
<nmsctlRun version="1">
  <description>gait-ceinms-rt walk36 + walk45, CEINMS-RT's calibrated subject and spline files, knee and ankle.</description>
  <model>../models/ceinms_rt_subject06_calibrated.xml</model>
  <tendon>stiff</tendon>
  <activation>exponential</activation>
  <dofs>knee_angle_r ankle_angle_r</dofs>
  <resultsDirectory>../results/gait_ceinms_rt_walk_ceinms_rt_calibrated</resultsDirectory>
  <trial name="walk36">  <!-- treadmill walking at 3.6 km/h, about 61 s at 100 Hz -->
    <excitations file="../../shared/data/gait-ceinms-rt/walk36/emgFilt.sto" type="envelope">
      <!-- CEINMS-RT's channel map (subject <Channels>): vas_int from both vasti, bifemsh from
           bifemlh; the other nine MTUs have a channel of their own name -->
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../../shared/data/gait-ceinms-rt/walk36/ik.sto"/>
    <jointMoments file="../../shared/data/gait-ceinms-rt/walk36/id.sto"/>
  </trial>
  <trial name="walk45">  <!-- treadmill walking at 4.5 km/h, about 61 s at 100 Hz -->
    <excitations file="../../shared/data/gait-ceinms-rt/walk45/emgFilt.sto" type="envelope">
      <!-- CEINMS-RT's channel map (subject <Channels>): vas_int from both vasti, bifemsh from
           bifemlh; the other nine MTUs have a channel of their own name -->
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../../shared/data/gait-ceinms-rt/walk45/ik.sto"/>
    <jointMoments file="../../shared/data/gait-ceinms-rt/walk45/id.sto"/>
  </trial>
</nmsctlRun>
