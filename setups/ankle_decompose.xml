<?xml version="1.0" encoding="UTF-8"?>
<!-- The chapter's example end to end, step 1 of 4 (README, "From motor units to function").
     The recording is simulated, not shipped (20 MB):
       nmsctl simulate ankle -o results/ankle_example/data
       nmsctl decompose setups/ankle_decompose.xml      -> results/ankle_example/decomposition
     Three 64-channel grids (GR08MM1305): tibialis anterior, soleus, medial gastrocnemius;
     isometric dorsiflexion then plantarflexion; ground truth next to the EMG. -->
<nmsctlDecompose version="1">
  <description>Simulated ankle muscles, 3 x 64 channels, 12 s, 20 dB SNR.</description>
  <resultsDirectory>../results/ankle_example/decomposition</resultsDirectory>
  <parameters>
    <silThreshold>0.9</silThreshold>
  </parameters>
  <grid name="ta" muscle="tibialis_anterior"><file format="hdf5">../results/ankle_example/data/ta.h5</file></grid>
  <grid name="sol" muscle="soleus"><file format="hdf5">../results/ankle_example/data/sol.h5</file></grid>
  <grid name="gm" muscle="medial_gastrocnemius"><file format="hdf5">../results/ankle_example/data/gm.h5</file></grid>
</nmsctlDecompose>
