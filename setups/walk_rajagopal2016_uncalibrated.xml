<?xml version="1.0" encoding="UTF-8"?>
<!-- One gait cycle of OpenSim's Rajagopal 2016 walking example (../shared/data/walk-rajagopal2016,
     opensim-core examples, Apache-2.0): a third subject, lab and model, used as a check only (no
     default was chosen on it; the defaults were chosen on CEINMS' test trials). Model imported
     from the scaled full-body model subject_walk_scaled.osim (models/rajagopal2016_knee_ankle_hip_r.xml;
     the import command is in its provenance): the 18 right-leg MTUs spanning knee, ankle and hip
     flexion that the 10 EMG channels can drive. Muscle parameters from the .osim file and its own
     Millard 2012 curves, sampled from OpenSim at import (the model's provenance item "curves"). Uncalibrated: strength coefficients 1 and nmsctl's default activation
     parameters. Elastic tendon, as OpenSim's Millard2012EquilibriumMuscle.
     Muscles with no channel are left out of the model, so their moments are missing from the
     prediction (nothing synthesises them in open loop):
       knee:  gracilis, sartorius, tensor fasciae latae (small knee moment arms);
       ankle: edl, ehl (dorsiflexors: 42 % of the dorsiflexors' summed max isometric force),
              fdl, fhl, tibialis posterior, peroneus brevis and longus (plantarflexors: 30 % of
              the plantarflexors' summed max isometric force);
       hip:   iliacus and psoas (the main hip flexors, 2448 N together), the adductors, gluteus minimus, piriformis,
              sartorius, tensor fasciae latae: the predicted hip flexion moment lacks most of its
              flexors.
     The processed envelopes are normalised to each channel's maximum in this trial (each max = 1),
     not to a maximal voluntary contraction: uncalibrated, excitations (and so forces) are larger
     than an MVC normalisation would give.
     Window: the coordinates cover 0.45-1.799 s, the EMG 0-2.39 s; the run covers the coordinates
     (activation starts at rest at the EMG's first sample, 0 s, so 0.45 s of EMG precede the window).
     Coordinates are in rad (header inDegrees=no); the ID columns are <coordinate>_moment, N m,
     with OpenSim's signs (knee flexion, ankle dorsiflexion, hip flexion positive).
     Reproduce: nmsctl run setups/walk_rajagopal2016_uncalibrated.xml -->
<nmsctlRun version="1">
  <description>walk-rajagopal2016, one gait cycle, model imported from subject_walk_scaled.osim (uncalibrated), knee, ankle and hip flexion.</description>
  <model>../models/rajagopal2016_knee_ankle_hip_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <dofs>knee_angle_r ankle_angle_r hip_flexion_r</dofs>
  <resultsDirectory>../results/walk_rajagopal2016_uncalibrated</resultsDirectory>
  <trial name="walk">
    <excitations file="../../shared/data/walk-rajagopal2016/electromyography.sto" type="envelope">
      <!-- triceps surae and tibialis anterior: one channel each, of the muscle's own name -->
      <mtu name="soleus_r"><channel>soleus</channel></mtu>
      <mtu name="tibant_r"><channel>tibialis_anterior</channel></mtu>
      <!-- one gastrocnemius channel for both heads (the model has medial and lateral) -->
      <mtu name="gasmed_r"><channel>gastrocnemius</channel></mtu>
      <mtu name="gaslat_r"><channel>gastrocnemius</channel></mtu>
      <!-- semimembranosus and semitendinosus: the medial hamstrings, recorded together -->
      <mtu name="semimem_r"><channel>medial_hamstrings</channel></mtu>
      <mtu name="semiten_r"><channel>medial_hamstrings</channel></mtu>
      <!-- biceps femoris: the surface electrode is over the long head; the short head (deep,
           same distal tendon) takes the same channel, as CEINMS-RT maps bifemsh from bifemlh -->
      <mtu name="bflh_r"><channel>biceps_femoris</channel></mtu>
      <mtu name="bfsh_r"><channel>biceps_femoris</channel></mtu>
      <!-- quadriceps: vastus lateralis, medialis and rectus femoris have channels; vastus
           intermedius (deep, no surface EMG) the mean of both vasti, as in CEINMS-RT's map -->
      <mtu name="vaslat_r"><channel>vastus_lateralis</channel></mtu>
      <mtu name="vasmed_r"><channel>vastus_medius</channel></mtu>
      <mtu name="vasint_r"><channel weight="0.5">vastus_lateralis</channel><channel weight="0.5">vastus_medius</channel></mtu>
      <mtu name="recfem_r"><channel>rectus_femoris</channel></mtu>
      <!-- gluteus maximus and medius: one channel each for the model's three bundles -->
      <mtu name="glmax1_r"><channel>gluteus_maximus</channel></mtu>
      <mtu name="glmax2_r"><channel>gluteus_maximus</channel></mtu>
      <mtu name="glmax3_r"><channel>gluteus_maximus</channel></mtu>
      <mtu name="glmed1_r"><channel>gluteus_medius</channel></mtu>
      <mtu name="glmed2_r"><channel>gluteus_medius</channel></mtu>
      <mtu name="glmed3_r"><channel>gluteus_medius</channel></mtu>
    </excitations>
    <jointAngles file="../../shared/data/walk-rajagopal2016/coordinates.sto"/>
    <jointMoments file="../../shared/data/walk-rajagopal2016/inverse_dynamics.sto"/>
    <timeRange start="0.45" end="1.799"/>
  </trial>
</nmsctlRun>
