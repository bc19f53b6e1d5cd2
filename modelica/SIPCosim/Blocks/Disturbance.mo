within SIPCosim.Blocks;
block Disturbance "Rectangular force pulses on the rod end, sampled (thesis 5.3); FMU Disturbance"
  parameter Real Ts(unit="s") = 0.001 "sample time";
  parameter Real t_start[4](each unit="s") = {5.0, 8.0, 0.0, 0.0} "start time of pulse i (thesis (5.3))";
  parameter Real duration[4](each unit="s") = {0.05, 0.05, 0.0, 0.0} "duration of pulse i (thesis (5.3))";
  parameter Real F_x[4](each unit="N") = {0.1, 0.0, 0.0, 0.0} "force along x0 of pulse i (thesis (5.3))";
  parameter Real F_y[4](each unit="N") = {0.0, 0.1, 0.0, 0.0} "force along y0 of pulse i (thesis (5.3))";
  output Real F_ext[2](each unit="N") "disturbance force on the rod end (2.18)";
equation
  // edges half a sample early: on the 1 ms grid a pulse covers exactly round(duration/Ts) samples
  when sample(0, Ts) then
    F_ext[1] = sum(if time >= t_start[i] - Ts/2 and time < t_start[i] + duration[i] - Ts/2 then F_x[i] else 0 for i in 1:4);
    F_ext[2] = sum(if time >= t_start[i] - Ts/2 and time < t_start[i] + duration[i] - Ts/2 then F_y[i] else 0 for i in 1:4);
  end when;
  annotation (Documentation(info="<html>
<p>Pulse i acts with (F_x[i], F_y[i]) on the rod end (2.18) for t_start[i] &lt;= t &lt;
t_start[i] + duration[i]; pulses add up. Defaults (5.3): 0.1 N for 50 ms along +x0 at 5 s and
along +y0 at 8 s. As pyfmu_controllers/disturbance.py. Not simulated here.</p>
</html>"));
end Disturbance;
