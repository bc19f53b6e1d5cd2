"""Every continuous model of modelica/SIPCosim, translated by pymoca, against the CasADi models.

At 50 random states, inputs and friction (and joint torque loop) parameters, the derivatives of
sip_physics are put into pymoca's DAE residual F(x, xdot, z, u, p) and the algebraic
variables z are solved (Gauss-Newton on all equations): the residual must vanish to 1e-9
relative. A negative control shows that a wrong derivative does not pass. A model pymoca
cannot translate fails here with pymoca's message (sip_plants.from_modelica.ModelicaError).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.sparse.linalg import spsolve

from sip_plants import from_modelica as fm
from sip_physics import pendulum, system
from sip_physics.parameters import load_parameter_set, unflatten, flatten

N_SAMPLES = 50
TOL = 1e-9
R0 = np.array([0.7621600689897066, 0.005, 0.0])  # r at q0 of (3.22)


def _cartesian(P):
    x, u = ca.SX.sym("x", 10), ca.SX.sym("u", 5)
    return ca.Function("f", [x, u], [pendulum.state_derivative(x, u[:3], u[3:], P)])


def _rigid(P):
    x, u = ca.SX.sym("x", 18), ca.SX.sym("u", 9)
    return ca.Function("f", [x, u], [system.state_derivative(x, u[:7], u[7:], P)])


def _elastic(P, K_tau, D_tau):
    x, u = ca.SX.sym("x", 32), ca.SX.sym("u", 9)
    return ca.Function("f", [x, u], [system.elastic_state_derivative(x, u[:7], u[7:], P, K_tau=list(K_tau),
                                                                     D_tau=list(D_tau))])


# Modelica class, Python state names in order (Modelica scalar names), Python input names
CASES = {
    "SphericalPendulumCartesian": (["qp[1]", "qp[2]", "qpd[1]", "qpd[2]"] + [f"r[{k}]" for k in (1, 2, 3)]
                                   + [f"rd[{k}]" for k in (1, 2, 3)],
                                   [f"rdd[{k}]" for k in (1, 2, 3)] + ["F_ext[1]", "F_ext[2]"]),
    "SphericalPendulumRobot": ([f"q[{i}]" for i in range(1, 10)] + [f"qd[{i}]" for i in range(1, 10)],
                               [f"tau[{i}]" for i in range(1, 8)] + ["F_ext[1]", "F_ext[2]"]),
    "SphericalPendulumRobotElastic": ([f"q[{i}]" for i in range(1, 10)] + [f"qd[{i}]" for i in range(1, 10)]
                                      + [f"theta[{i}]" for i in range(1, 8)] + [f"thetad[{i}]" for i in range(1, 8)],
                                      [f"tau[{i}]" for i in range(1, 8)] + ["F_ext[1]", "F_ext[2]"]),
}
CASES["ElasticExperimentPlant"] = CASES["SphericalPendulumRobotElastic"]


def experiment_plant_parameters() -> dict[str, tuple[str, list[float]]]:
    """The plant parameters the scenario thesis-experiment-friction sets (its own, those of
    thesis-experiment-gains it extends and the torque-loop parameter set), by base name:
    ``{"K_tau": ("1..7", [...]), "fc": ("8..9", [...]), ...}``."""
    from cosim.scenario import load_scenario

    prm = load_scenario("thesis-experiment-friction").fmus["plant"].parameters
    groups: dict[str, dict[int, float]] = {}
    for key, val in prm.items():
        base, idx = key.rstrip("]").split("[")
        groups.setdefault(base, {})[int(idx)] = float(val)
    out = {}
    for base, vals in groups.items():
        lo, hi = min(vals), max(vals)
        assert sorted(vals) == list(range(lo, hi + 1)), f"{base}: not one index range"
        out[base] = (f"{lo}..{hi}", [vals[i] for i in range(lo, hi + 1)])
    return out


@pytest.fixture(scope="module")
def translated(pymoca_models):
    """name -> DaeSX or the ModelicaError (raised in the test that needs it)."""
    return {name: m if isinstance(m, Exception) else fm.to_sx(m, name) for name, m in pymoca_models.items()}


def _get(translated, name):
    dae = translated[name]
    if isinstance(dae, Exception):
        pytest.fail(f"pymoca: {dae}")
    return dae


def _random_case(name, rng, pset):
    """Random state, input and Python parameters; the matching Modelica parameter overrides."""
    P = pset.params
    flat = list(flatten(P))
    fv = rng.uniform(0, 0.5, 9)
    fc = rng.uniform(0, 0.5, 9)
    n_fv = 1 + 5 + 9 * 10 + 14
    flat[n_fv:n_fv + 9] = fv
    flat[n_fv + 9:n_fv + 18] = fc
    Pr = unflatten(flat)
    over = {**{f"fv[{i}]": fv[i - 1] for i in range(1, 10)}, **{f"fc[{i}]": fc[i - 1] for i in range(1, 10)}}
    if name == "SphericalPendulumCartesian":
        x = np.r_[rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2), R0 + rng.uniform(-0.2, 0.2, 3),
                  rng.uniform(-1, 1, 3)]
        u = rng.uniform(-5, 5, 5)
        return _cartesian(Pr)(x, u), x, u, over
    q = rng.uniform(-2, 2, 9)
    qd = rng.uniform(-2, 2, 9)
    u = np.r_[rng.uniform(-50, 50, 7), rng.uniform(-5, 5, 2)]
    if name == "SphericalPendulumRobot":
        x = np.r_[q, qd]
        return _rigid(Pr)(x, u), x, u, over
    if name == "ElasticExperimentPlant":  # the scenario's values, set by the Modelica class itself
        exp = experiment_plant_parameters()
        flat = list(flatten(P))
        fc = np.zeros(9)
        lo = int(exp["fc"][0].split("..")[0])
        fc[lo - 1:lo - 1 + len(exp["fc"][1])] = exp["fc"][1]
        flat[n_fv:n_fv + 9] = np.zeros(9)
        flat[n_fv + 9:n_fv + 18] = fc
        Pr, over = unflatten(flat), {}
        K_tau, D_tau = np.array(exp["K_tau"][1]), np.array(exp["D_tau"][1])
    else:
        K_tau, D_tau = rng.uniform(0, 20, 7), rng.uniform(0, 400, 7)
        over |= {**{f"K_tau[{i}]": K_tau[i - 1] for i in range(1, 8)},
                 **{f"D_tau[{i}]": D_tau[i - 1] for i in range(1, 8)}}
    x = np.r_[q, qd, q[:7] + rng.uniform(-0.01, 0.01, 7), qd[:7] + rng.uniform(-1, 1, 7)]
    return _elastic(Pr, K_tau, D_tau)(x, u), x, u, over


class Residual:
    """F(xdot, z) = 0 of a translated model with x, u, p given; sparse Newton on v = [xdot; z]."""

    def __init__(self, dae):
        self.dae = dae
        self.nx = dae.xdot.numel()
        v = ca.vertcat(dae.xdot, dae.z)
        args = [v, dae.x, dae.u, dae.p]
        self.F = ca.Function("F", args, [dae.residual])
        self.J = ca.Function("J", args, [ca.jacobian(dae.residual, v)])

    def eval(self, v, x, u, p):
        return np.array(self.F(v, x, u, p)).ravel(), self.J(v, x, u, p).sparse()

    def solve(self, xd0, x, u, p, iters=20):
        """v = [xdot; z] solving the DAE (Newton from xdot = xd0 and a generic z: at z = 0 the
        Jacobian is singular, e.g. the joint axes z_i vanish)."""
        v = np.r_[xd0, np.random.default_rng(0).uniform(0.1, 1.0, self.dae.z.numel())]
        for _ in range(iters):
            r, J = self.eval(v, x, u, p)
            step = spsolve(J.tocsc(), r)
            v = v - step
            if np.max(np.abs(step)) <= 1e-14 * (1 + np.max(np.abs(v))):
                return v
        raise AssertionError(f"Newton on the DAE did not converge in {iters} iterations")

    def relative(self, v, x, u, p):
        """max over equations of |F_i| / (sum of the magnitudes of its terms); a round-off floor
        1e-12 (1 + |v|_inf) sum_j |dF_i/dv_j| keeps a variable that is exactly 0 in theory and
        1e-17 after Newton from counting as a relative error of 1."""
        r, J = self.eval(v, x, u, p)
        A = abs(J)
        scale = A @ np.abs(v) + np.abs(r - J @ v) + 1e-12 * (1 + np.max(np.abs(v))) * np.asarray(A.sum(axis=1)).ravel()
        return float(np.max(np.abs(r) / scale))


def _params(dae, over):
    p = dae.p_default.copy()
    for k, n in enumerate(dae.p_names):
        if n in over:
            p[k] = over[n]
    return p


@pytest.mark.parametrize("name", list(CASES))
def test_translated_dae_holds_with_casadi_derivatives(translated, pset, name):
    dae = _get(translated, name)
    states, inputs = CASES[name]
    assert sorted(dae.x_names) == sorted(states), "state names differ from the FMU's"
    assert sorted(dae.u_names) == sorted(inputs), "input names differ from the FMU's"
    xi = [states.index(n) for n in dae.x_names]   # Modelica entry -> Python index
    ui = [inputs.index(n) for n in dae.u_names]
    R = Residual(dae)
    rng = np.random.default_rng(13)
    worst_res = worst_xd = 0.0
    for _ in range(N_SAMPLES):
        xd_py, x, u, over = _random_case(name, rng, pset)
        xd_py = np.array(xd_py).ravel()
        x_mo, xd_mo, u_mo, p = x[xi], xd_py[xi], u[ui], _params(dae, over)
        v = R.solve(xd_mo, x_mo, u_mo, p)           # xdot and z solved from the Modelica DAE
        worst_xd = max(worst_xd, np.max(np.abs(v[:R.nx] - xd_mo)) / (1 + np.max(np.abs(xd_mo))))
        v[:R.nx] = xd_mo                            # the CasADi model's derivatives
        worst_res = max(worst_res, R.relative(v, x_mo, u_mo, p))
    print(f"{name}: DAE residual {worst_res:.2e} relative, |xdot_modelica - xdot_casadi| {worst_xd:.2e}")
    assert worst_res < TOL, f"{name}: DAE residual {worst_res:.3g} relative with the CasADi derivatives"
    assert worst_xd < TOL
    # negative control: a derivative wrong by 1e-6 relative shows in the residual
    bad = v.copy()
    k = int(np.argmax([n.startswith(("qd", "qpd")) for n in dae.x_names]))
    bad[k] *= 1 + 1e-6
    assert R.relative(bad, x_mo, u_mo, p) > 10 * TOL


def test_translation_failure_carries_pymocas_message(tmp_path):
    """A model pymoca cannot translate is an error with pymoca's message, never a skip."""
    pkg = tmp_path / "Bad"
    pkg.mkdir()
    (pkg / "package.mo").write_text("within;\npackage Bad\nend Bad;\n")
    (pkg / "Twice.mo").write_text("within Bad;\nfunction Twice\n  input Real x;\n  output Real y;\n"
                                  "algorithm\n  y := 2*x;\nend Twice;\n")
    (pkg / "M.mo").write_text("within Bad;\nmodel M\n  Real x(start = 1);\nequation\n"
                              "  der(x) = -Bad.Twice(x);\nend M;\n")
    with pytest.raises(fm.ModelicaError, match=r"(?s)pymoca cannot translate Bad.M: RuntimeError: .*Function name is not valid"):
        fm.translate("Bad.M", tmp_path)
    (pkg / "U.mo").write_text("within Bad;\nmodel U\n  Real x(start = 1);\n  Real y;\nequation\n"
                              "  der(x) = -x;\nend U;\n")
    with pytest.raises(fm.ModelicaError, match="1 equations for 2 unknowns"):
        fm.translate("Bad.U", tmp_path)


def test_elastic_initial_equations_give_the_fmus_rest_state(translated, pset):
    """Initial equations + DAE, solved together (u = 0): the motors start where the FMU starts
    them, theta = q0 + K^-1 g_r(q0) (system.elastic_rest_motor_angles)."""
    dae = _get(translated, "SphericalPendulumRobotElastic")
    w = ca.vertcat(dae.x, dae.xdot, dae.z)
    eqs = ca.vertcat(dae.initial_residual, dae.residual)
    assert eqs.numel() == w.numel()
    u0 = np.zeros(dae.u.numel())
    F = ca.Function("F", [w, dae.p], [ca.substitute(eqs, dae.u, u0)])
    J = ca.Function("J", [w, dae.p], [ca.jacobian(ca.substitute(eqs, dae.u, u0), w)])
    v = np.random.default_rng(0).uniform(0.1, 1.0, w.numel())
    for _ in range(30):
        step = spsolve(J(v, dae.p_default).sparse().tocsc(), np.array(F(v, dae.p_default)).ravel())
        v = v - step
        if np.max(np.abs(step)) < 1e-14 * (1 + np.max(np.abs(v))):
            break
    x0 = dict(zip(dae.x_names, v[:dae.x.numel()]))
    q = ca.SX.sym("q", 9)
    theta_py = np.array(ca.Function("t", [q], [system.elastic_rest_motor_angles(q, pset.params)])(pset.q0)).ravel()
    theta_mo = np.array([x0[f"theta[{i}]"] for i in range(1, 8)])
    assert np.array_equal([x0[f"q[{i}]"] for i in range(1, 10)], pset.q0)
    np.testing.assert_allclose(theta_mo, theta_py, rtol=0, atol=1e-12)
    assert np.max(np.abs(theta_mo - pset.q0[:7])) > 1e-4  # the springs do carry the gravity torques
