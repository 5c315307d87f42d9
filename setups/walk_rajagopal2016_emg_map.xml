<?xml version="1.0" encoding="UTF-8"?>
<!-- The channel map of setups/walk_rajagopal2016_uncalibrated.xml as a CEINMS excitation generator,
     shared by the 22-MTU setups (walk_rajagopal2016_22mtus_*.xml): the 10 EMG channels of OpenSim's
     Rajagopal 2016 walking example onto 18 MTUs. One gastrocnemius channel drives both heads, the
     medial hamstrings channel semimembranosus and semitendinosus, the biceps femoris channel both
     heads, vastus intermedius the mean of both vasti, and the gluteus channels the model's three
     bundles each. The other MTUs of a model are left to <unmappedMTUs> of the setup. -->
<emgGenerator>
  <mapping>
    <emg id="soleus_r" operation="assign">soleus</emg>
    <emg id="tibant_r" operation="assign">tibialis_anterior</emg>
    <emg id="gasmed_r" operation="assign">gastrocnemius</emg>
    <emg id="gaslat_r" operation="assign">gastrocnemius</emg>
    <emg id="semimem_r" operation="assign">medial_hamstrings</emg>
    <emg id="semiten_r" operation="assign">medial_hamstrings</emg>
    <emg id="bflh_r" operation="assign">biceps_femoris</emg>
    <emg id="bfsh_r" operation="assign">biceps_femoris</emg>
    <emg id="vaslat_r" operation="assign">vastus_lateralis</emg>
    <emg id="vasmed_r" operation="assign">vastus_medius</emg>
    <emg id="vasint_r" operation="mean">vastus_lateralis vastus_medius</emg>
    <emg id="recfem_r" operation="assign">rectus_femoris</emg>
    <emg id="glmax1_r" operation="assign">gluteus_maximus</emg>
    <emg id="glmax2_r" operation="assign">gluteus_maximus</emg>
    <emg id="glmax3_r" operation="assign">gluteus_maximus</emg>
    <emg id="glmed1_r" operation="assign">gluteus_medius</emg>
    <emg id="glmed2_r" operation="assign">gluteus_medius</emg>
    <emg id="glmed3_r" operation="assign">gluteus_medius</emg>
  </mapping>
</emgGenerator>
