<?xml version="1.0" encoding="UTF-8"?>
<!-- The lab example's channel map (docs/lab-data.md): the C3D labels of example_data/lab_c3d/*.c3d
     onto the 11 MTUs of the gait2392 right-leg model, as a CEINMS excitation generator shared by
     setups/calibrate_lab_c3d.xml and setups/lab_c3d.xml. Vastus intermedius (deep, no surface EMG)
     takes the mean of both vasti, the short head of biceps femoris the long head's channel. -->
<emgGenerator>
  <mapping>
    <emg id="soleus_r" operation="assign">R_Soleus.EMG1</emg>
    <emg id="med_gas_r" operation="assign">R_GasMed.EMG2</emg>
    <emg id="lat_gas_r" operation="assign">R_GasLat.EMG3</emg>
    <emg id="tib_ant_r" operation="assign">R_TibAnt.EMG4</emg>
    <emg id="semimem_r" operation="assign">R_SemiMem.EMG5</emg>
    <emg id="bifemlh_r" operation="assign">R_BicFem.EMG6</emg>
    <emg id="bifemsh_r" operation="assign">R_BicFem.EMG6</emg>
    <emg id="vas_lat_r" operation="assign">R_VasLat.EMG7</emg>
    <emg id="rect_fem_r" operation="assign">R_RecFem.EMG8</emg>
    <emg id="vas_med_r" operation="assign">R_VasMed.EMG9</emg>
    <emg id="vas_int_r" operation="mean">R_VasLat.EMG7 R_VasMed.EMG9</emg>
  </mapping>
</emgGenerator>
