<?xml version="1.0" encoding="UTF-8"?>
<!-- The lab example, step 2 of docs/lab-data.md: calibrate the model imported from the lab's .osim
     (step 1 writes it to results/lab_c3d_model/) on trial walk_a (a C3D file of raw EMG, 6-10 s of
     walk36 with synthetic raw EMG: example_data/lab_c3d/ATTRIBUTION.md), and predict the held-out
     trial walk_b (10-16 s). Every channel's envelope is divided by its maximum in the MVC series
     example_data/lab_c3d/mvc.c3d, as in setups/lab_c3d.xml, so the calibrated strengths mean the
     same there.
     Knee and ankle, elastic tendon; the parameters and the short budget of
     setups/calibrate_example_walk36.xml.
       nmsctl calibrate setups/calibrate_lab_c3d.xml -->
<nmsctlCalibration version="1">
  <model>../results/lab_c3d_model/gait2392_knee_ankle_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <resultsDirectory>../results/calibrate_lab_c3d</resultsDirectory>
  <calibratedModel>gait2392_knee_ankle_r_calibrated.xml</calibratedModel>
  <optimizer><leastSquares starts="2" seed="1" maxEvaluations="4000" polishEvaluations="0"/></optimizer>
  <emgNormalisation method="mvc">
    <mvc file="../example_data/lab_c3d/mvc.c3d"/>   <!-- every channel: its largest envelope in the MVC series -->
  </emgNormalisation>
  <step name="knee_ankle">
    <dofs>knee_angle_r ankle_angle_r</dofs>
    <objective><fibreLengthBand lower="0.5" upper="1.5" weight="100"/></objective>
    <parameter name="c1" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="c2" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="shapeFactor" sharing="single"><absolute lo="-2.999" hi="-0.001"/></parameter>
    <parameter name="tendonSlackLength" sharing="single"><relative lo="0.85" hi="1.15"/></parameter>
    <parameter name="emDelay" sharing="single"><absolute lo="0.0" hi="0.08"/></parameter>
    <parameter name="strengthCoefficient" sharing="groups">
      <group>soleus_r</group>
      <group>med_gas_r lat_gas_r</group>
      <group>tib_ant_r</group>
      <group>vas_med_r vas_int_r vas_lat_r</group>
      <group>rect_fem_r</group>
      <group>bifemlh_r semimem_r bifemsh_r</group>
      <absolute lo="0.5" hi="2.5"/>
    </parameter>
  </step>
  <trial name="walk_a">
    <excitations file="../example_data/lab_c3d/walk_a.c3d" type="raw">
      <mapping file="lab_c3d_emg_map.xml"/>
    </excitations>
    <jointAngles file="../example_data/walk36/ik.sto"/>
    <jointMoments file="../example_data/walk36/id.sto"/>
    <timeRange start="6" end="9.99"/>
    <cycleStarts event="Foot Strike" context="Right"/>
  </trial>
  <validation>
    <trial name="walk_b">
      <excitations file="../example_data/lab_c3d/walk_b.c3d" type="raw">
        <mapping file="lab_c3d_emg_map.xml"/>
      </excitations>
      <jointAngles file="../example_data/walk36/ik.sto"/>
      <jointMoments file="../example_data/walk36/id.sto"/>
      <timeRange start="10" end="15.99"/>
      <cycleStarts event="Foot Strike" context="Right"/>
    </trial>
  </validation>
</nmsctlCalibration>
