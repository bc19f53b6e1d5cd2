within;
package SIPCosim "Spherical inverted pendulum on a KUKA LWR IV+: the plant of the sip-cosim FMUs in Modelica"
  annotation (
    version = "0.1.0",
    Documentation(info="<html>
<p>The plant models of the sip-cosim project (diploma thesis: swing-up and stabilization of a
spherical inverted pendulum on a 7-axis KUKA LWR IV+), written so that a Modelica user can read,
modify and re-export them, and so that the FMUs of the project can replace the components one
by one (same input, output and parameter names).</p>
<ul>
<li><b>Plants</b>: the pendulum with Cartesian acceleration input (2.18-2.25), the rigid 9-DOF
robot and pendulum (2.35-2.43), the elastic-joint extension (4.26) with the joint torque
controller (4.27); joint friction on every joint.</li>
<li><b>Data</b>: one record per body with the inertial data and its source.</li>
<li><b>Blocks</b>: the sampled sensor model (14-bit quantization, calibration offsets, D-T1
velocity filter) and the disturbance force pulses.</li>
<li><b>Examples</b>: plant, sensors and disturbance connected with the FMUs' variable names.</li>
</ul>
<p>No library is needed: units are written out as <code>unit=</code> attributes in the
notation of Modelica.Units.SI. The plants are checked against the project's CasADi models by
translating them with pymoca (tests/modelica); see modelica/README.md.</p>
</html>"));
end SIPCosim;
