within SIPCosim.Examples;
block JointPD "Sampled joint PD holding the robot at q0: a stand-in for the controller FMUs (not from the thesis)"
  parameter Real Ts(unit="s") = 0.001 "sample time";
  parameter Real q_ref[7](each unit="rad") = {0.5235987755982988, -1.5707963267948966, -1.5707963267948966,
    1.0471975511965976, 0.0, 0.5235987755982988, 1.5707963267948966} "held posture: q0 of (3.22)";
  parameter Real Kp[7](each unit="N.m/rad") = {2000, 2000, 1000, 1000, 500, 200, 200} "stiffness (assumed)";
  parameter Real Kd[7](each unit="N.m.s/rad") = {60, 60, 30, 30, 15, 5, 5} "damping (assumed)";
  input Real q_meas[9](each unit="rad") "measured joint angles (Sensors)";
  input Real qd_meas[9](each unit="rad/s") "measured joint velocities (Sensors)";
  output Real tau[7](each unit="N.m") "joint torques, the name of the Supervisor FMU's output";
equation
  when sample(0, Ts) then
    for i in 1:7 loop
      tau[i] = Kp[i]*(q_ref[i] - q_meas[i]) - Kd[i]*qd_meas[i];
    end for;
  end when;
  annotation (Documentation(info="<html>
<p>Only there to close the loop of the example without the swing-up and stabilization
controllers (SwingUpLQR, CascadeStabilizer, Supervisor), which exist as FMUs only. Without
gravity compensation the robot sags by about g_r/Kp (a few hundredths of a radian).
Assumed gains; not tested.</p>
</html>"));
end JointPD;
