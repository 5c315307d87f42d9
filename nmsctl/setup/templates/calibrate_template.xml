<?xml version="1.0" encoding="UTF-8"?>
<!-- nmsctl calibration setup (printed by: nmsctl calibrate with option print-template).
     As printed it calibrates the shipped example: the gait2392 knee-ankle model on 6-10 s of
     the real walking trial walk36, knee and ankle, with a short least-squares budget (about a
     minute on a quiet machine). Relative paths resolve against the folder of THIS file. Child order is free.
     Every element is described in docs/setup-reference.md ("Calibration setup").
     Check it without calibrating:  nmsctl calibrate THIS.xml (option check)
     Then run the calibrated model: nmsctl run RUN.xml (option model: results/calibrate_example/
     gait2392_knee_ankle_r_calibrated.xml) -->
<nmsctlCalibration version="1">
  <description>Calibrate the example model on 4 s of walking (knee and ankle).</description>

  <!-- The model to calibrate: an nmsctl model XML or a CEINMS subject XML; the calibrated
       model is written in the same format. -->
  <model>../models/gait2392_knee_ankle_r.xml</model>

  <!-- The forward model used while calibrating, as in a run setup. -->
  <tendon>elastic</tendon>
  <activation>exponential</activation>
  <!-- Optional: <tolerance>1e-6</tolerance> (equilibrium, normalised fibre length);
       <forceVelocityScale>1</forceVelocityScale> (fv pulled toward 1: 1 + k (fv - 1), k in [0, 1]). -->

  <!-- Where calibration.json goes (nmsctl calibrate -o DIR overrides it), and the calibrated
       model's file name, always written inside that folder. -->
  <resultsDirectory>../results/calibrate_example</resultsDirectory>
  <calibratedModel>gait2392_knee_ankle_r_calibrated.xml</calibratedModel>

  <!-- The search: least squares from the model's values plus (starts - 1) Latin-hypercube
       starts. maxEvaluations is a hard limit on the objective evaluations; polishEvaluations
       (0 = none) the budget of an annealing polish after it. For a real subject raise both
       (defaults 3 starts, 20000 and 8000). CEINMS' simulated annealing instead:
       <simulatedAnnealing><T>20</T><rt>0.3</rt><NS>15</NS><NT>5</NT><epsilon>1e-5</epsilon>
         <noEpsilon>4</noEpsilon><maxNoEval>200000</maxNoEval><seed>0</seed></simulatedAnnealing> -->
  <optimizer><leastSquares starts="2" seed="1" maxEvaluations="4000" polishEvaluations="0"/></optimizer>

  <!-- One or more steps, run in order, each from the previous step's model. A step fits the
       moments of its DOFs by calibrating the MTUs spanning them. -->
  <step name="knee_ankle">
    <dofs>knee_angle_r ankle_angle_r</dofs>
    <!-- Optional objective terms: a penalty on normalised fibre lengths outside the band;
         <failedEquilibriumWeight>100</failedEquilibriumWeight>; <dofWeight dof="knee_angle_r">1</dofWeight>;
         <prior weight="0"/> (pull toward the uncalibrated values). -->
    <objective><fibreLengthBand lower="0.5" upper="1.5" weight="100"/></objective>
    <!-- Each calibrated parameter: sharing="single" (one value per MTU), "global" (one for all
         the step's MTUs) or "groups" (one per <group>); the range is <absolute lo hi> (the
         value) or <relative lo hi> (a factor on each MTU's model value). Names: c1, c2,
         shapeFactor, emDelay, strengthCoefficient, optimalFibreLength, tendonSlackLength,
         maxContractionVelocity, damping, percentageChange, maxIsometricForce. -->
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

  <!-- Calibration trials: exactly as in a run setup (nmsctl run with option print-template),
       with the inverse-dynamics moments to fit. Several trials are fitted together. -->
  <trial name="walk36">
    <excitations file="../example_data/walk36/emg.sto" type="envelope">
      <mtu name="vas_int_r"><channel weight="0.5">vas_lat_r</channel><channel weight="0.5">vas_med_r</channel></mtu>
      <mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu>
    </excitations>
    <jointAngles file="../example_data/walk36/ik.sto"/>
    <jointMoments file="../example_data/walk36/id.sto"/>
    <timeRange start="6" end="10"/>
  </trial>

  <!-- Optional: held-out prediction next to the fit, on other trials (names distinct from the
       calibration trials) and/or each calibration trial predicted by a calibration on the others:
  <validation leaveOneTrialOut="false">
    <trial name="walk36_late"> ... <timeRange start="10" end="22"/> </trial>
  </validation>
       Optional: prediction bands from N more calibrations on resampled trials or gait cycles:
  <uncertainty bootstrap="20" seed="0" level="0.95" over="cycles"/>
  -->
</nmsctlCalibration>
