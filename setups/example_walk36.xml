<?xml version="1.0" encoding="UTF-8"?>
<!-- The embedded real example: 10-22 s of CEINMS-RT's walk36 (treadmill walking at 3.6 km/h,
     example_data/walk36/, Apache-2.0, see its ATTRIBUTION.md) with the model that
     `nmsctl import-osim` made from the same OpenSim model, gait2392.osim
     (models/gait2392_knee_ankle_r.xml; the import command is in its provenance). Knee and ankle,
     elastic tendon. 6-10 s is the calibration window of setups/calibrate_example_walk36.xml, so
     the 10-22 s simulated here are never seen by the calibration. The README's first command
     calibrates, runs this setup with the calibrated model and writes the report; run alone, it
     simulates the uncalibrated imported model. -->
<nmsctlRun version="1">
  <description>Real walking (gait-ceinms-rt walk36, 10-22 s), model imported from gait2392.osim, knee and ankle.</description>
  <model>../models/gait2392_knee_ankle_r.xml</model>        <!-- nmsctl model or CEINMS subject -->
  <tendon>elastic</tendon>                                  <!-- stiff | elastic -->
  <activation>exponential</activation>                      <!-- exponential | piecewise -->
  <dofs>knee_angle_r ankle_angle_r</dofs>                   <!-- default: every model DOF -->
  <resultsDirectory>../results/example_walk36</resultsDirectory>
  <trial name="walk36">
    <excitations file="../example_data/walk36/emg.sto" type="envelope">
      <!-- CEINMS-RT's channel map: vas_int from both vasti, bifemsh from bifemlh; the other
           nine MTUs have a channel of their own name -->
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../example_data/walk36/ik.sto"/>     <!-- or <mtuLengths> + <momentArms> -->
    <jointMoments file="../example_data/walk36/id.sto"/>    <!-- inverse dynamics (optional) -->
    <timeRange start="10" end="22"/>                        <!-- seconds (optional) -->
  </trial>
</nmsctlRun>
