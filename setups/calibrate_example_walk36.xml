<?xml version="1.0" encoding="UTF-8"?>
<!-- Calibrate the model imported from gait2392.osim on 6-10 s of the embedded real example
     (example_data/walk36), knee and ankle: c1, c2, shape factor and tendon slack length per MTU,
     one maximum contraction velocity and damping, strength per muscle group; the force-velocity
     curve's deviation from 1 halved, a prior toward the imported values (weight 10) and the
     fibre-length penalty's band 0.6-1.4 l0: the choice of the nested cross-validation on
     walk36 <-> walk45 (candidate D-band, studies/nested_cv_calibration.py, docs/calibration.md).
     Least squares from the model's values and one Latin-hypercube start, no annealing polish (a
     short budget, so the first command of the README stays quick). Then run the held-out 10-22 s
     (setups/example_walk36.xml):
       nmsctl calibrate setups/calibrate_example_walk36.xml
       nmsctl run setups/example_walk36.xml (option model: results/calibrate_example_walk36/gait2392_knee_ankle_r_calibrated.xml)
     Plausibility (printed after the calibration, docs/calibration.md): the 1st percentile of six
     MTUs' fibre lengths sits at 0.58-0.59 l0, at the edge of the penalty's band (the imported
     model uncalibrated reaches down to 0.30 l0, semimembranosus), and lateral gastrocnemius carries
     up to 0.24 F_iso of passive force in late stance; the earlier setup (no prior, band 0.5-1.5, a
     delay per MTU) ended with 21 of 61 parameters at a bound, vasti at 0.50-0.55 l0 and lateral
     gastrocnemius at 1.5 l0 carrying 459 N of passive force. -->
<nmsctlCalibration version="1">
  <model>../models/gait2392_knee_ankle_r.xml</model>
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <forceVelocityScale>0.5</forceVelocityScale>
  <resultsDirectory>../results/calibrate_example_walk36</resultsDirectory>
  <calibratedModel>../results/calibrate_example_walk36/gait2392_knee_ankle_r_calibrated.xml</calibratedModel>
  <optimizer><leastSquares starts="2" seed="1" maxEvaluations="4000" polishEvaluations="0"/></optimizer>
  <step name="knee_ankle">
    <dofs>knee_angle_r ankle_angle_r</dofs>
    <objective><fibreLengthBand lower="0.6" upper="1.4" weight="100"/><prior weight="10"/></objective>
    <parameter name="c1" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="c2" sharing="single"><absolute lo="-0.95" hi="-0.05"/></parameter>
    <parameter name="shapeFactor" sharing="single"><absolute lo="-2.999" hi="-0.001"/></parameter>
    <parameter name="tendonSlackLength" sharing="single"><relative lo="0.85" hi="1.15"/></parameter>
    <parameter name="maxContractionVelocity" sharing="global"><absolute lo="5" hi="20"/></parameter>
    <parameter name="damping" sharing="global"><absolute lo="0" hi="0.1"/></parameter>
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
  <trial name="walk36">
    <excitations file="../example_data/walk36/emg.sto" type="envelope">
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../example_data/walk36/ik.sto"/>
    <jointMoments file="../example_data/walk36/id.sto"/>
    <timeRange start="6" end="10"/>
  </trial>
</nmsctlCalibration>
