"""Your own controller FMU, as a worked example (docs/own-controller.md).

``UprightLQR`` replaces the cascade stabilizer of the system sip-loop: a stationary LQR (4.4)
in joint space at the upright equilibrium, tau = tau_eq + K (x_eq - x_meas), with
x = [q; qd] (18 states), x_eq = [q_r^0 (3.22), pendulum upright, at rest], tau_eq the gravity
torque there and K from the weights (5.1) of the thesis's swing-up controller, designed on the
zero-order-hold model (4.7) of the linearized rigid system (4.6). It has the interface of the
cascade's slot (inputs q_meas[1..9], qd_meas[1..9], enable; outputs tau[1..7]) and is built
by the project's own builder into a Co-Simulation FMU with a 1 ms sample time. K, x_eq and
tau_eq are FMU parameters, so a scenario can retune it without rebuilding.

Run ``python examples/own-controller/upright_lqr.py`` to write UprightLQR.fmu beside this
file; ``upright-lqr.toml`` plugs it into the shipped system with one line.
"""

from __future__ import annotations

import sys
from pathlib import Path

import casadi as ca
import numpy as np

from fmu_build.contract import BOOLEAN, SAMPLED, Component, Var
from fmu_build.fmu import build_fmu
from sip_physics import system
from sip_physics.parameters import load_parameter_set
from pyfmu_controllers.tvlqr import stationary_lqr, zoh
from pyfmu_controllers.weights import TS, TVLQR_SIMULATION


def design(pset=None, weights=TVLQR_SIMULATION, Ts: float = TS):
    """The equilibrium, its gravity torque and the LQR gain: ``(x_eq, tau_eq, K)``."""
    pset = pset or load_parameter_set()
    q_eq = np.concatenate([pset.q0[:7], [0.0, 0.0]])       # robot at (3.22), pendulum up
    x_eq = np.concatenate([q_eq, np.zeros(9)])
    qs = ca.SX.sym("q", 9)
    g = ca.Function("g", [qs], [system.gravity_vector(qs, pset.params)])
    tau_eq = np.array(g(q_eq)).ravel()[:7]                 # holds the robot and the pendulum
    A, B = system.linearization(pset.params)(x_eq, tau_eq)  # (4.6b-c) at the equilibrium
    Phi, Gamma = zoh(np.array(A), np.array(B), Ts)           # (4.7)
    K, _ = stationary_lqr(Phi, Gamma, weights.Q, weights.R)  # (4.4), tau - tau_eq = K (x - x_eq)
    return x_eq, tau_eq, -K


def definition(x_eq, tau_eq, K, Ts: float = TS) -> Component:
    """tau = tau_eq + K (x_eq - [q_meas; qd_meas]); no states, direct feedthrough."""
    q, qd, enable = ca.SX.sym("q_meas", 9), ca.SX.sym("qd_meas", 9), ca.SX.sym("enable")
    k, xe, te = ca.SX.sym("K", 7, 18), ca.SX.sym("x_eq", 18), ca.SX.sym("tau_eq", 7)
    tau = te + ca.mtimes(k, xe - ca.vertcat(q, qd))
    # x = [q; qd]: angles in rad, then rates in rad/s; K maps them to torques
    x_unit = ["rad"] * 9 + ["rad/s"] * 9
    k_unit = ["N.m/rad"] * 9 + ["N.m.s/rad"] * 9
    params = ([Var(f"K[{i + 1},{j + 1}]", k_unit[j], "state feedback gain (4.4)", float(K[i, j]))
               for j in range(18) for i in range(7)]            # column-major, as ca.SX.sym
              + [Var(f"x_eq[{j + 1}]", x_unit[j], "equilibrium state [q; qd]", float(x_eq[j]))
                 for j in range(18)]
              + [Var(f"tau_eq[{i + 1}]", "N.m", "gravity torque at the equilibrium",
                     float(tau_eq[i])) for i in range(7)])
    inputs = ([Var(f"q_meas[{i + 1}]", "rad", "measured joint angle", float(x_eq[i]))
               for i in range(9)]
              + [Var(f"qd_meas[{i + 1}]", "rad/s", "measured joint velocity", 0.0) for i in range(9)]
              + [Var("enable", "", "set by the supervisor; not needed by this law", 0.0, type=BOOLEAN)])
    return Component(
        kind=SAMPLED, name="UprightLQR", description="stationary joint-space LQR (4.4) at the upright posture",
        x=ca.SX(0, 1), u=ca.vertcat(q, qd, enable), p=ca.vertcat(ca.vec(k), xe, te),
        t=ca.SX.sym("t"), y=tau, x_next=ca.SX(0, 1), x0=ca.SX(0, 1), states=[],
        inputs=inputs, outputs=[Var(f"tau[{i + 1}]", "N.m", "joint torque") for i in range(7)],
        parameters=params, Ts=Ts)


def build(out_dir: Path = Path(__file__).parent) -> Path:
    """Design and build UprightLQR.fmu into ``out_dir``; returns its path."""
    return build_fmu(definition(*design()), Path(out_dir))


if __name__ == "__main__":
    print(build(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent))
