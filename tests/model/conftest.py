import casadi as ca
import numpy as np
import pytest

from sip_physics import system


@pytest.fixture(scope="session")
def rigid(pset):
    """Numeric CasADi functions of the rigid 9-DOF model at the default parameters."""
    P = pset.params
    q = ca.SX.sym("q", 9)
    qd = ca.SX.sym("qd", 9)
    qdd = ca.SX.sym("qdd", 9)
    tau = ca.SX.sym("tau", 7)
    F = ca.SX.sym("F", 2)
    D = system.mass_matrix(q, P)
    C = system.coriolis_matrix(q, qd, P)
    fns = {
        "D": ca.Function("D", [q], [D]),
        "C": ca.Function("C", [q, qd], [C]),
        "Ddot": ca.Function("Ddot", [q, qd], [ca.reshape(ca.jtimes(ca.vec(D), q, qd), 9, 9)]),
        "g": ca.Function("g", [q], [system.gravity_vector(q, P)]),
        "bias": ca.Function("bias", [q, qd, F], [system.bias_forces(q, qd, F, P)]),
        "id": ca.Function("id", [q, qd, qdd], [system.inverse_dynamics(q, qd, qdd, None, P)]),
        "fd": ca.Function("fd", [q, qd, tau, F], [system.forward_dynamics(q, qd, tau, F, P)]),
        "tau_ext": ca.Function("tau_ext", [q, F], [system.external_torque(q, F, P)]),
        "energy": ca.Function("E", [q, qd], [system.energy(q, qd, P)]),
    }
    return {k: (lambda f: (lambda *a: np.array(f(*a)).squeeze()))(f) for k, f in fns.items()}


def random_states(n, seed=1):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, 9), rng.uniform(-2, 2, 9)) for _ in range(n)]
