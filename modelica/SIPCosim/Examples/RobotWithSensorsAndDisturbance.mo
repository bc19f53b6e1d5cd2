within SIPCosim.Examples;
model RobotWithSensorsAndDisturbance "Rigid robot and pendulum, 14-bit sensors with D-T1 filter, disturbance pulses, joint PD"
  SIPCosim.Plants.SphericalPendulumRobot plant "FMU SphericalPendulumRobot";
  SIPCosim.Blocks.Sensors sensors(quantize = {0, 0, 0, 0, 0, 0, 0, 1, 1}, velocity_filter = 1)
    "FMU Sensors as in the scenario thesis-swingup-sensors: 14-bit q8, q9, D-T1 velocities";
  SIPCosim.Blocks.Disturbance disturbance "FMU Disturbance with the pulses of (5.3)";
  SIPCosim.Examples.JointPD controller "stand-in for SwingUpLQR/CascadeStabilizer/Supervisor";
equation
  // the connections of cosim/scenarios/*.toml, with the FMUs' variable names
  sensors.q = plant.q;
  sensors.qd = plant.qd;
  controller.q_meas = sensors.q_meas;
  controller.qd_meas = sensors.qd_meas;
  plant.tau = controller.tau;
  plant.F_ext = disturbance.F_ext;
  annotation (
    experiment(StopTime = 10, Interval = 0.001),
    Documentation(info="<html>
<p>The plant hangs the pendulum below the tool (q0 of (3.22) and (2.24b)); the pulses of (5.3)
at 5 s and 8 s swing it, and the sensors measure q8, q9 with 14-bit quantization and filtered
velocities. Replace any component by the FMU of the same name: the equations above keep
their meaning. Not simulated here (no Modelica tool runs in the project's CI); the plant alone
is checked against the CasADi model (tests/modelica).</p>
</html>"));
end RobotWithSensorsAndDisturbance;
