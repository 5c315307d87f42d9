<?xml version="1.0" encoding="UTF-8"?>
<!-- OpenSim's Rajagopal 2016 walk (one gait cycle, ../shared/data/walk-rajagopal2016, Apache-2.0) with
     a model of 22 MTUs and 10 EMG channels (models/rajagopal2016_knee_ankle_hip_r22.xml): the 18
     MTUs of setups/walk_rajagopal2016_uncalibrated.xml, mapped by the shared CEINMS excitation
     generator walk_rajagopal2016_emg_map.xml, plus edl_r, ehl_r, iliacus_r and psoas_r, which no
     channel records. No <mtu> line is written for them: <unmappedMTUs> says what to do
     (open loop; the four MTUs without a channel get zero excitation (passive force only)).
     Uncalibrated, envelopes normalised to this trial's maxima, elastic tendon: a check, nothing was
     chosen on it (docs/lab-data.md, "Muscles without a channel").
     Reproduce: nmsctl run setups/walk_rajagopal2016_22mtus_zero.xml -->
<nmsctlRun version="1">
  <description>walk-rajagopal2016, one gait cycle, 22 MTUs and 10 EMG channels (zero).</description>
  <model>../models/rajagopal2016_knee_ankle_hip_r22.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <dofs>knee_angle_r ankle_angle_r hip_flexion_r</dofs>
  <resultsDirectory>../results/walk_rajagopal2016_22mtus_zero</resultsDirectory>
  <unmappedMTUs policy="zero"/>
  <trial name="walk">
    <excitations file="../../shared/data/walk-rajagopal2016/electromyography.sto" type="envelope">
      <mapping file="walk_rajagopal2016_emg_map.xml"/>
    </excitations>
    <jointAngles file="../../shared/data/walk-rajagopal2016/coordinates.sto"/>
    <jointMoments file="../../shared/data/walk-rajagopal2016/inverse_dynamics.sto"/>
    <timeRange start="0.45" end="1.799"/>
  </trial>
</nmsctlRun>
