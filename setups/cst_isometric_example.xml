<?xml version="1.0" encoding="UTF-8"?>
<!-- Neural-data-driven end to end: motor-unit discharges decoded from HD-EMG drive the model.
     First decompose the synthetic tibialis anterior recording, then run:
       nmsctl decompose setups/decompose_example.xml
       nmsctl run setups/cst_isometric_example.xml
     The cumulative spike train (CST) of the decoded units is the excitation of tibialis anterior
     (smoothed with a 0.2 s Hann window, i.e. the low-frequency discharge rate that modulates
     force, then Eq. 1); the other ankle muscles are silent; the
     posture is isometric. Output: the dorsiflexion moment and ankle stiffness the decoded
     discharges produce. -->
<nmsctlRun version="1">
  <model>../models/lower_limb_knee_ankle_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <dofs>ankle_angle_r</dofs>
  <resultsDirectory>../results/cst_isometric_example</resultsDirectory>
  <trial name="ta_isometric">
    <excitations file="../results/decompose_example/cst.sto" type="cst" smoothing="0.2">
      <mtu name="tib_ant_r"><channel>tibialis_anterior</channel></mtu>
      <mtu name="per_tert_r"/>
      <mtu name="per_brev_r"/>
      <mtu name="per_long_r"/>
      <mtu name="med_gas_r"/>
      <mtu name="lat_gas_r"/>
      <mtu name="soleus_r"/>
    </excitations>
    <jointAngles file="../example_data/isometric_ik.mot"/>
  </trial>
</nmsctlRun>
