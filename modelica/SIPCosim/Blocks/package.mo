within SIPCosim;
package Blocks "Sampled blocks: sensors and disturbance pulses (the FMUs Sensors and Disturbance)"
  annotation (Documentation(info="<html>
<p>Discrete-time blocks sampled every <code>Ts</code> = 1 ms (<code>when sample(0, Ts)</code>),
with the parameters, inputs and outputs of the controller FMUs of the same name
(pyfmu_controllers/sensors.py, pyfmu_controllers/disturbance.py). pymoca's CasADi backend has no
<code>sample()</code>, so these blocks are parsed and flattened by the tests, and their
parameter defaults compared with the Python ones, but they are not simulated here.</p>
</html>"));
end Blocks;
