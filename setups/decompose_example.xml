<?xml version="1.0" encoding="UTF-8"?>
<!-- Decompose the synthetic example recording (example_data/hdemg_example.h5, made by
     tools/make_example_hdemg.py with ground truth in hdemg_example_truth.csv):
     nmsctl decompose setups/decompose_example.xml   -> results/decompose_example/
     The file has 50 Hz interference and a disconnected electrode (channel 23): both are
     found and handled automatically (notch; the channel is left out and reported). -->
<nmsctlDecompose version="1">
  <description>Synthetic tibialis anterior, 64 channels (GR08MM1305), 6 s trapezoid, 20 dB SNR.</description>
  <resultsDirectory>../results/decompose_example</resultsDirectory>
  <writeOpenhdemg>true</writeOpenhdemg>
  <parameters>
    <silThreshold>0.9</silThreshold>
    <powerLine>auto</powerLine>
  </parameters>
  <grid name="ta" muscle="tibialis_anterior">
    <file format="hdf5">../example_data/hdemg_example.h5</file>
  </grid>
</nmsctlDecompose>
