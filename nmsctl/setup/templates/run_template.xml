<?xml version="1.0" encoding="UTF-8"?>
<!-- nmsctl run setup (printed by: nmsctl run with option print-template).
     Relative paths resolve against the folder of THIS file. Child order is free.
     Units: SI (m, N, s); angles in the joint-angle file follow its inDegrees header
     unless unit="deg|rad" is given. -->
<nmsctlRun version="1">
  <description>What this run is for.</description>

  <!-- Subject model: an nmsctl model XML (<nmsctlModel>) or a CEINMS subject XML (<subject>). -->
  <model>../models/gait2392_knee_ankle_r.xml</model>

  <!-- stiff: l_m from l_mt - l_ts;  elastic: fibre/tendon force equilibrium each frame. -->
  <tendon>elastic</tendon>
  <!-- exponential (Eq. 2, -3 < A < 0) or piecewise (Manal & Buchanan 2003, 0 < A <= 0.12).
       Default: the model's <defaults><activation>. -->
  <activation>exponential</activation>
  <!-- Optional: equilibrium tolerance in normalised fibre length (default 1e-6). -->
  <tolerance>1e-6</tolerance>
  <!-- Optional: only these DOFs (and the MTUs spanning them). Default: all model DOFs. -->
  <dofs>knee_angle_r ankle_angle_r</dofs>
  <!-- Optional: a closed-loop mode (default open loop), e.g.
       <mode type="hybrid"><predictedMTUs>psoas_r iliacus_r</predictedMTUs></mode>
       or CEINMS' execution file as it is: <mode file="execution_hybrid.xml"/>
       (types: openLoop staticOptimisation emgAssisted hybrid synergyExtrapolation). -->
  <!-- Where results go (nmsctl run -o DIR overrides it). -->
  <resultsDirectory>../results/example</resultsDirectory>

  <!-- One <trial> per trial; its name names the output folder. -->
  <trial name="walk36">
    <!-- Excitations: type="envelope" (normalised linear envelopes, 0..1), "raw" (raw EMG: the
         envelope is computed: band-pass bandLow-bandHigh Hz, rectify, low-pass lowPass Hz,
         normalise to the max), "cst" (cumulative spike trains), or "muTwitch" (mu_twitch.sto of
         nmsctl analyze twitch: motor-unit-specific twitches, Eq. 1 not applied again). -->
    <excitations file="../example_data/walk36/emg.sto" type="envelope">
      <!-- MTUs not listed use the channel of the same name. A CEINMS excitation generator can
           supply the mapping: <mapping file="excitation_generator.xml"/> -->
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel weight="1">bifemlh_r</channel></mtu>
    </excitations>
    <!-- Kinematics, either joint angles (MTU lengths and moment arms from the model's B-splines)
         with optional DOF -> column mapping ... -->
    <jointAngles file="../example_data/walk36/ik.sto">
      <!-- <dof name="knee_angle_r" column="knee_angle_r"/> -->
    </jointAngles>
    <!-- ... or precomputed MTU lengths and one moment-arm file per DOF (CEINMS / OpenSim
         MuscleAnalysis style):
    <mtuLengths file="lmt.txt"/>
    <momentArms dof="R_knee_fe" file="R_knee_feMa.txt"/>
    -->
    <!-- Optional inverse-dynamics moments (repeatable); columns '<dof>', '<dof>_moment' or
         '<dof>_force' are found automatically, or map them explicitly. -->
    <jointMoments file="../example_data/walk36/id.sto">
      <!-- <dof name="knee_angle_r" column="knee_angle_r_moment"/> -->
    </jointMoments>
    <!-- Optional: the part of the trial to simulate, seconds. -->
    <timeRange start="10" end="22"/>
  </trial>
</nmsctlRun>
