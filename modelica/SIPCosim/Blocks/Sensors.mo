within SIPCosim.Blocks;
block Sensors "Encoder quantization, calibration offsets and D-T1 velocity filter, sampled (thesis 5.1, 5.2, 6.1.3-6.1.4); FMU Sensors"
  constant Real pi = 3.141592653589793;
  parameter Real Ts(unit="s") = 0.001 "sample time of every controller (4.7, 6.1.2)";
  parameter Real quantize[9](each unit="1") = {0, 0, 0, 0, 0, 0, 0, 0, 0}
    "1: quantize the angle of joint i (the thesis quantizes q8, q9 with 14-bit encoders, 5.1)";
  parameter Real encoder_bits(unit="1") = 14 "encoder resolution in bits per revolution (5.1, 6.1.3)";
  parameter Real q_offset[9](each unit="rad") = {0, 0, 0, 0, 0, 0, 0, 0, 0}
    "calibration offset added to the measured angle of joint i ((5.8) in the calibration scenario)";
  parameter Real velocity_filter(unit="1") = 0 "1: velocities from the D-T1 filter (6.2); 0: true velocities (5.1, 6.1.4)";
  parameter Real T1(unit="s") = 0.015 "time constant of the D-T1 filter (5.2), (6.2), 6.1.4";
  parameter Real dt1_exact_zoh(unit="1") = 0 "0: filter as printed in (6.2); 1: exact zero-order-hold equivalent of (5.2)";
  input Real q[9](each unit="rad") "true joint angles (plant)";
  input Real qd[9](each unit="rad/s") "true joint velocities (plant)";
  output Real q_meas[9](each unit="rad") "measured joint angles";
  output Real qd_meas[9](each unit="rad/s") "measured (filtered) joint velocities";
protected
  final parameter Real delta(unit="rad") = 2*pi/2^encoder_bits "quantization step 2 pi / 2^bits";
  final parameter Real e(unit="1") = exp(-Ts/T1) "pole of the sampled D-T1 filter";
  final parameter Real c(unit="1/s") = if dt1_exact_zoh > 0.5 then 1/T1 else (1 - e)/Ts
    "gain: (1 - e)/Ts as printed in (6.2), or 1/T1 (exact ZOH)";
  discrete Real x_filter[9](each unit="rad/s", each start = 0, each fixed = true) "D-T1 filter state x_qd (6.2)";
  discrete Real x_eff[9](each unit="rad/s") "filter state used at this sample";
  discrete Real initialized(unit="1", start = 0, fixed = true) "1 after the first sample (filter initialized by 6.3)";
equation
  when sample(0, Ts) then
    for i in 1:9 loop
      // round to the nearest step, halves upwards: |Q(q) - q| <= delta/2 (5.1); offset after (5.8)
      q_meas[i] = (if quantize[i] > 0.5 then delta*floor(q[i]/delta + 0.5) else q[i]) + q_offset[i];
      x_eff[i] = if pre(initialized) > 0.5 then pre(x_filter[i]) else -c*q_meas[i] "(6.3a)";
      qd_meas[i] = if velocity_filter > 0.5 then x_eff[i] + c*q_meas[i] else qd[i] "(6.2a)";
      x_filter[i] = e*x_eff[i] - c*(1 - e)*q_meas[i] "(6.2b)";
    end for;
    initialized = 1;
  end when;
  annotation (Documentation(info="<html>
<p>Per joint i = 1..9, each effect switched by a parameter (defaults: ideal sensors), as
pyfmu_controllers/sensors.py:</p>
<ul>
<li>quantization: Q(q) = delta floor(q/delta + 1/2), delta = 2 pi / 2^encoder_bits;</li>
<li>calibration offset added after quantization (5.8);</li>
<li>velocity from the zero-order-hold discretized D-T1 filter G(s) = s/(T1 s + 1) of the measured
angle (6.2)-(6.3): qd_k = x_k + c q_k, x_{k+1} = e x_k - c (1 - e) q_k, e = exp(-Ts/T1),
x_0 = -c q_0.</li>
</ul>
<p>The FMU evaluates its outputs from the inputs whenever they are read; at the sample instants
(the 1 ms communication points) both are the same. Not simulated here (see the package
documentation of Blocks).</p>
</html>"));
end Sensors;
