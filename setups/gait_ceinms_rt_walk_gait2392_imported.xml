<?xml version="1.0" encoding="UTF-8"?>
<!-- CEINMS-RT's walking trials (../shared/data/gait-ceinms-rt, Apache-2.0) with the model nmsctl
     imported from the same OpenSim model, gait2392.osim (models/gait2392_knee_ankle_r.xml; the
     import command is in its provenance): the eleven MTUs of CEINMS-RT's subject, muscle
     parameters and Thelen 2003 curves (with gait2392's curve parameters) from the .osim file,
     B-splines over knee, ankle and hip flexion fitted to OpenSim's path lengths. Uncalibrated:
     strength coefficients 1 and nmsctl's default activation parameters. Elastic tendon, as
     OpenSim's Thelen2003Muscle. Reproduce: nmsctl run setups/gait_ceinms_rt_walk_gait2392_imported.xml -->
<nmsctlRun version="1">
  <description>gait-ceinms-rt walk36 + walk45, model imported from gait2392.osim (uncalibrated), knee and ankle.</description>
  <model>../models/gait2392_knee_ankle_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <dofs>knee_angle_r ankle_angle_r</dofs>
  <resultsDirectory>../results/gait_ceinms_rt_walk_gait2392_imported</resultsDirectory>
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
