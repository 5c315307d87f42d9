<?xml version="1.0" encoding="UTF-8"?>
<!-- The chapter's example end to end (README, "From motor units to function"): ankle moment and
     stiffness from the simulated truth: every unit's true twitch (simulator), the reference for R2.
       nmsctl run setups/ankle_truth.xml -->
<nmsctlRun version="1">
  <model>../models/lower_limb_knee_ankle_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <dofs>ankle_angle_r</dofs>
  <resultsDirectory>../results/ankle_example/run_truth</resultsDirectory>
  <trial name="ankle_isometric">
    <excitations file="../results/ankle_example/data/truth_activation.sto" type="muTwitch">
      <mtu name="tib_ant_r"><channel>tibialis_anterior</channel></mtu>
      <mtu name="soleus_r"><channel>soleus</channel></mtu>
      <mtu name="med_gas_r"><channel>medial_gastrocnemius</channel></mtu>
      <mtu name="per_tert_r"/>
      <mtu name="per_brev_r"/>
      <mtu name="per_long_r"/>
      <mtu name="lat_gas_r"/>
    </excitations>
    <jointAngles file="../results/ankle_example/data/isometric_ik.mot"/>
  </trial>
</nmsctlRun>
