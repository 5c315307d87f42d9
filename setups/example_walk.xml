<?xml version="1.0" encoding="UTF-8"?>
<!-- The embedded default: a synthetic walking-like trial (example_data/, made by
     tools/make_example_data.py with ground truth) run through the default knee + ankle model.
     nmsctl run setups/example_walk.xml   -> results/example_walk/ -->
<nmsctlRun version="1">
  <description>Synthetic walking, 15 MTUs, knee + ankle, elastic tendon.</description>
  <model>../models/lower_limb_knee_ankle_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <resultsDirectory>../results/example_walk</resultsDirectory>
  <trial name="walk">
    <excitations file="../example_data/walk_excitations.sto" type="envelope">
      <!-- MTUs without their own channel; all others use the channel of the same name -->
      <mtu name="per_tert_r"><channel>per_long_r</channel></mtu>
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="semiten_r"><channel>semimem_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../example_data/walk_ik.mot"/>
    <jointMoments file="../example_data/walk_id.sto"/>
    <timeRange start="0.5" end="5.5"/>
  </trial>
</nmsctlRun>
