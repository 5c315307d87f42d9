<?xml version="1.0" encoding="UTF-8"?>
<!-- Held-out validation of setups/calibrate_gait_ceinms_rt_walk36.xml on walk45 (4.5 km/h,
     about 61 s, never seen by the calibration); run the calibration first. -->
<nmsctlRun version="1">
  <model>../results/calibrate_gait_ceinms_rt_walk36/gait2392_knee_ankle_r_calibrated.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <dofs>knee_angle_r ankle_angle_r</dofs>
  <resultsDirectory>../results/gait_ceinms_rt_walk45_heldout</resultsDirectory>
  <trial name="walk45">
    <excitations file="../../shared/data/gait-ceinms-rt/walk45/emgFilt.sto" type="envelope">
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../../shared/data/gait-ceinms-rt/walk45/ik.sto"/>
    <jointMoments file="../../shared/data/gait-ceinms-rt/walk45/id.sto"/>
  </trial>
</nmsctlRun>
