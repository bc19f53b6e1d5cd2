"""The worked example of docs/own-controller.md, executed: a controller FMU of one's own,
plugged into the shipped system sip-loop with one line, compared with the shipped cascade.

The doc and this test share their sources: the scenario snippet in the doc is the file
examples/own-controller/upright-lqr.toml that this test runs, the design code in the doc is
the source of ``design()`` in examples/own-controller/upright_lqr.py that builds the FMU
here, and the table of numbers in the doc is regenerated from the runs and compared.

Numbers: (1) against linear theory: after the switch the loop is the design's discrete
closed loop x+ = (Phi - Gamma K) x + Gamma_F F (4.4, 4.7), so the pendulum's response to the
0.1 N pulse at 5 s must match the linear prediction started from the co-simulated state just
before the pulse: within 6 % in peak, and within 0.6 % for a pulse ten times smaller (the
residual is quadratic in the amplitude: the nonlinearity of the plant, not a wiring error);
(2) against the shipped controller: both keep the pendulum up, the switch happens at the same
instant (the swing-up is untouched), and the doc's `cosim compare` output and table of numbers
are what the runs give.
"""

from __future__ import annotations

import importlib.util
import inspect
import os
import re
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from cosim.master import simulate
from cosim.results import run_scenario
from cosim.scenario import ScenarioError, load_scenario, resolve

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "own-controller"
DOC = ROOT / "docs" / "own-controller.md"


def _example_module():
    spec = importlib.util.spec_from_file_location("upright_lqr", EXAMPLE / "upright_lqr.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


U = _example_module()


@pytest.fixture(scope="module")
def example(tmp_path_factory, request):
    """The example folder as a user has it after running upright_lqr.py: the scenario file and
    UprightLQR.fmu side by side (in a temporary folder)."""
    env = os.environ.get("COSIM_TEST_FMU_DIR")
    build = Path(env) if env else request.getfixturevalue("project_fmus")
    d = tmp_path_factory.mktemp("own_controller")
    shutil.copy(EXAMPLE / "upright-lqr.toml", d / "upright-lqr.toml")
    U.build(d)
    return d, build


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", DOC.read_text(), re.S)


def test_the_doc_shows_the_files_the_test_uses():
    scenario = (EXAMPLE / "upright-lqr.toml").read_text()
    assert scenario in _blocks("toml")
    assert inspect.getsource(U.design) in "\n".join(_blocks("python"))
    # one line plugs it in: the only line naming an FMU
    assert [ln for ln in scenario.splitlines() if ".fmu" in ln] == [
        'fmus.cascade.file = "./UprightLQR.fmu"   # the one line: relative to this file']


def test_a_replacement_without_the_slot_names_the_slot_interface(example, tmp_path):
    """An FMU in the cascade's slot that lacks a connected variable: the error names the
    system's connection, the closest names and, as section 1 says, the slot's interface."""
    _, build = example
    scn = tmp_path / "wrong.toml"
    scn.write_text(f'system = "sip-loop"\nstop_time = 1.0\nfmus.cascade.file = "{build}/Supervisor.fmu"\n')
    with pytest.raises(ScenarioError) as ei:
        resolve(load_scenario(scn), fmu_dir=build)
    e = ei.value
    assert e.file.endswith("sip-loop.toml") and e.key == "connections[6].to"
    assert e.message == "unknown variable 'qd_meas[1]' of FMU 'cascade'"
    assert e.hint == (
        'did you mean "q_meas[1]", "q_meas[9]", "q_meas[8]"?; cascade is Supervisor.fmu, swapped '
        f"by {scn}: fmus.cascade.file; a replacement needs the variables the system connects: "
        "inputs enable, q_meas[1..9], qd_meas[1..9], outputs tau[1..7]")


def test_the_example_fmu_passes_the_compliance_checks(example):
    from fmu_build.validate import validate_fmu

    d, _ = example
    assert validate_fmu(d / "UprightLQR.fmu") == []


def _linear_model(pset=None):
    from sip_physics import system
    from sip_physics.parameters import load_parameter_set
    from pyfmu_controllers.tvlqr import zoh

    pset = pset or load_parameter_set()
    x_eq, tau_eq, K = U.design(pset)
    x, u, F = ca.SX.sym("x", 18), ca.SX.sym("u", 7), ca.SX.sym("F", 2)
    f = system.state_derivative(x, u, F, pset.params)
    lin = ca.Function("lin", [x, u, F], [ca.jacobian(f, x), ca.jacobian(f, u), ca.jacobian(f, F)])
    A, B, E = (np.array(m) for m in lin(x_eq, tau_eq, np.zeros(2)))
    Phi, G = zoh(A, np.hstack([B, E]), 0.001)
    return x_eq, Phi - G[:, :7] @ K, G[:, 7:]


def _pulse_response(res, x_eq, A_cl, G_F, t_from=4.9, n=1000):
    X = np.column_stack([res.get(f"plant.q[{i}]") for i in range(1, 10)]
                        + [res.get(f"plant.qd[{i}]") for i in range(1, 10)])
    F = np.column_stack([res.get("plant.F_ext[1]"), res.get("plant.F_ext[2]")])
    k0 = int(np.argmin(abs(res.time - t_from)))
    x = X[k0] - x_eq
    pred = [x]
    for k in range(k0, k0 + n):
        x = A_cl @ x + G_F @ F[k]
        pred.append(x)
    return X[k0:k0 + n + 1, 7:9] - x_eq[7:9], np.array(pred)[:, 7:9]


def test_the_own_controller_matches_its_linear_design(example):
    d, build = example
    x_eq, A_cl, G_F = _linear_model()
    slowest = max(abs(np.linalg.eigvals(A_cl)))
    assert slowest < 1 and "|z| = %.4f" % slowest in DOC.read_text()  # stable, as the doc says
    s = load_scenario(d / "upright-lqr.toml")
    assert s.fmus["cascade"].file == str(d / "UprightLQR.fmu")
    r = resolve(s, fmu_dir=build)
    # the cascade's own diagnostics are not part of the slot: left out, with a note
    assert "cascade" not in {f for (f, _), _ in r.scenario.record}
    assert any("UprightLQR.fmu" in n and "r_d[1..3]" in n for n in r.notes)
    res = simulate(r)
    cosim_q, lin_q = _pulse_response(res, x_eq, A_cl, G_F)
    peak_c, peak_l = np.abs(cosim_q).max(0), np.abs(lin_q).max(0)
    assert np.degrees(peak_c[1]) > 1.0                      # the 0.1 N push along +y0 at 5 s...
    np.testing.assert_allclose(peak_c, peak_l, rtol=0.06)    # ...as the linear closed loop says
    # ten times smaller: the error shrinks about a hundredfold (quadratic: nonlinearity)
    small = load_scenario(d / "upright-lqr.toml")
    for k in ("F_x[1]", "F_y[2]"):
        small.fmus["disturbance"].parameters[k] = 0.01
    res_s = simulate(resolve(small, fmu_dir=build), stop_time=6.0)
    cq_s, lq_s = _pulse_response(res_s, x_eq, A_cl, G_F)
    np.testing.assert_allclose(np.abs(cq_s).max(0), np.abs(lq_s).max(0), rtol=0.006)
    big_err = np.abs(cosim_q - lin_q).max()
    small_err = np.abs(cq_s - lq_s).max()
    assert 50 < big_err / small_err < 200


def _numbers_table(m_stab: dict, m_own: dict) -> str:
    rows = [("swing-up success", lambda m: "yes" if m["swingup_success"] else "no"),
            ("switch time [s]", lambda m: f"{m['switch_time_s']:.3f}"),
            ("max pendulum deflection q8, q9 [deg]",
             lambda m: ", ".join(f"{v:.2f}" for v in m["max_pendulum_deflection_deg"]))]
    lines = ["| | thesis-stabilization (cascade) | upright-lqr (own controller) |",
             "| --- | --- | --- |"]
    lines += [f"| {label} | {f(m_stab)} | {f(m_own)} |" for label, f in rows]
    return "\n".join(lines)


def test_compare_with_the_shipped_controller_as_in_the_doc(example, tmp_path):
    d, build = example
    kw = dict(quiet=True, plots=False, fmu_dir=build)
    stab = run_scenario("thesis-stabilization", out_dir=tmp_path / "stab", **kw).metrics
    own = run_scenario(d / "upright-lqr.toml", out_dir=tmp_path / "own", **kw).metrics
    assert stab["swingup_success"] and own["swingup_success"]
    assert own["switch_time_s"] == stab["switch_time_s"]  # the swing-up is the shipped one
    assert max(own["max_pendulum_deflection_deg"]) < 10    # kept up through both pulses
    table = _numbers_table(stab, own)
    assert table in DOC.read_text(), "docs/own-controller.md: regenerate the table:\n" + table
    # the doc's `cosim compare` output, but for the machine-dependent real-time factor
    from cosim.metrics import format_table

    printed = [ln for ln in format_table([stab, own]).splitlines() if "real-time" not in ln]
    shown = [ln for ln in re.findall(r"```text\n(.*?)```", DOC.read_text(), re.S)[0].splitlines()
             if "real-time" not in ln]
    assert shown == printed, "docs/own-controller.md: regenerate the compare output:\n" + \
        "\n".join(printed)
