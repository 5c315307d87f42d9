<?xml version="1.0" encoding="UTF-8"?>
<!-- The lab example, step 3 of docs/lab-data.md: run both trials (C3D files of raw EMG,
     example_data/lab_c3d/) with the calibrated model, then report. walk_a (6-10 s) is the
     calibration trial, walk_b (10-16 s) held out. EMG normalised as in the calibration: each
     channel's envelope divided by its maximum in the MVC series; the cycles of the report are the
     C3D files' right foot strikes. Commands (docs/lab-data.md): nmsctl run setups/lab_c3d.xml with
     the option model results/calibrate_lab_c3d/gait2392_knee_ankle_r_calibrated.xml, then
     nmsctl report setups/lab_c3d.xml with the option calibration results/calibrate_lab_c3d.
     Run without the model option, it simulates the uncalibrated imported model. -->
<nmsctlRun version="1">
  <description>Lab example: two C3D trials of raw EMG (walk36 with synthetic raw EMG), model imported from gait2392_right_leg.osim, knee and ankle.</description>
  <model>../results/lab_c3d_model/gait2392_knee_ankle_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <dofs>knee_angle_r ankle_angle_r</dofs>
  <resultsDirectory>../results/lab_c3d</resultsDirectory>
  <emgNormalisation method="mvc">
    <mvc file="../example_data/lab_c3d/mvc.c3d"/>   <!-- every channel: its largest envelope in the MVC series -->
  </emgNormalisation>
  <trial name="walk_a">
    <excitations file="../example_data/lab_c3d/walk_a.c3d" type="raw">
      <mapping file="lab_c3d_emg_map.xml"/>
    </excitations>
    <jointAngles file="../example_data/walk36/ik.sto"/>
    <jointMoments file="../example_data/walk36/id.sto"/>
    <timeRange start="6" end="9.99"/>
    <cycleStarts event="Foot Strike" context="Right"/>
  </trial>
  <trial name="walk_b">
    <excitations file="../example_data/lab_c3d/walk_b.c3d" type="raw">
      <mapping file="lab_c3d_emg_map.xml"/>
    </excitations>
    <jointAngles file="../example_data/walk36/ik.sto"/>
    <jointMoments file="../example_data/walk36/id.sto"/>
    <timeRange start="10" end="15.99"/>
    <cycleStarts event="Foot Strike" context="Right"/>
  </trial>
</nmsctlRun>
