within SIPCosim.Examples;
model ElasticExperimentPlant
  "Elastic plant with the joint torque loop (4.27) and the pendulum-bearing friction of the scenario thesis-experiment-friction"
  // values of cosim/scenarios/thesis-experiment-friction.toml [fmus.plant] (checked by
  // tests/modelica/test_parameters.py); all ASSUMED there: K_tau = 10, D_tau = 1.4 sqrt(11 K B),
  // Coulomb friction of the pendulum axes fitted to the limit cycle of thesis 6.3
  extends SIPCosim.Plants.SphericalPendulumRobotElastic(
    K_tau = {10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0},
    D_tau = {360.0, 360.0, 254.0, 254.0, 147.0, 147.0, 147.0},
    fc = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0e-3, 3.0e-4},
    fv = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0});
  annotation (Documentation(info="<html>
<p>The plant of the experiment scenario (thesis 6.3): elastic joints (4.26), the robot's joint
torque controller (4.27) with the assumed gains K_tau = 10 and D_tau for a damping ratio of 0.7,
and tanh-smoothed Coulomb friction on the passive pendulum axes, fc[8] = 3 mN m (slip ring) and
fc[9] = 0.3 mN m (bearings), which reproduce the limit cycle of 6.3 (q8 3.6 deg, q9 0.32 deg)
in the co-simulation. Translated by pymoca and checked against the CasADi model with these
values (tests/modelica).</p>
</html>"));
end ElasticExperimentPlant;
