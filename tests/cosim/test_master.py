"""The master on small FMUs built with the project's builder, against closed-form results.

- a gain feeding an integrator back: x_{k+1} = (1 - K h) x_k exactly (RK4 on a constant
  input is exact), Gauss-Seidel; with Jacobi the gain sees x one step late;
- a damped oscillator with a constant input: equal to fmpy.simulate_fmu on the same FMU and
  to the analytic solution;
- algebraic loops and FMU errors name the FMUs, variables, calls and times.
"""

from __future__ import annotations

import math
import re
import shutil
import zipfile

import numpy as np
import pytest

from cosim.graph import find_algebraic_loop, schedule
from cosim.master import FmuError, Master, simulate
from cosim.scenario import AlgebraicLoopError, Connection, load_scenario, resolve
from cosim_test_models import feedback_scenario

H = 1e-3


def _loop(k: float, *, stop: float, coupling: str) -> str:
    """The feedback loop with the coupling scheme and the plant's input recorded."""
    return feedback_scenario(k, stop=stop, coupling=coupling, step_size=0.001, description=None,
                             record=("plant.x", "ctrl.y", "plant.u"))


def run(path, **kw):
    return simulate(resolve(load_scenario(path)), **kw)


def test_gauss_seidel_proportional_feedback_is_exact(scenario_file):
    K = 2.0
    res = run(scenario_file(_loop(-K, stop=1.0, coupling="gauss-seidel")))
    k = np.arange(1001)
    assert res.steps == 1000 and res.time.shape == (1001,)
    np.testing.assert_allclose(res.time, k * H, rtol=0, atol=1e-15)
    x_exact = (1 - K * H) ** k
    np.testing.assert_allclose(res.get("plant.x"), x_exact, rtol=1e-12, atol=0)
    # the controller output at t_k already uses x(t_k): same instant
    np.testing.assert_allclose(res.get("ctrl.y"), -K * x_exact, rtol=1e-12)
    # a connected input is recorded as the value set, equal to its source
    np.testing.assert_array_equal(res.get("plant.u"), res.get("ctrl.y"))
    assert res.get("plant.x")[-1] == pytest.approx(math.exp(-2.0), rel=3e-3)  # ZOH of the gain


def test_jacobi_is_exactly_one_step_late(scenario_file):
    K = 2.0
    path = scenario_file(_loop(-K, stop=1.0, coupling="gauss-seidel"))
    res_gs = run(path)
    res_j = run(path, coupling="jacobi")
    assert res_j.coupling == "jacobi"
    # reference: u_0 = -K x_0 (consistent initial exchange), then u_k = -K x_{k-1}
    x = np.empty(1001)
    x[0] = 1.0
    u = np.empty(1001)
    for i in range(1000):
        u[i] = -K * x[max(i - 1, 0)]
        x[i + 1] = x[i] + H * u[i]
    u[1000] = -K * x[999]
    np.testing.assert_allclose(res_j.get("plant.x"), x, rtol=1e-12)
    np.testing.assert_allclose(res_j.get("ctrl.y"), u, rtol=1e-12)
    # the controller output of Jacobi at t_k is Gauss-Seidel's (on the Jacobi states) at t_(k-1)
    np.testing.assert_allclose(res_j.get("ctrl.y")[1:], -K * res_j.get("plant.x")[:-1], rtol=1e-12)
    assert not np.allclose(res_j.get("plant.x"), res_gs.get("plant.x"), rtol=1e-6)


def test_feedthrough_chain_is_ordered_from_the_graph(scenario_file):
    # FMUs and connections listed out of order: plant -> g1 -> g2 -> plant
    text = """
stop_time = 0.5
fmu_dir = "@FMU_DIR@"
[fmus.g2]
file = "Gain.fmu"
parameters = { k = 3.0 }
[fmus.plant]
file = "Integrator.fmu"
[fmus.g1]
file = "Gain.fmu"
parameters = { k = -1.0 }
[[connections]]
from = "g2.y"
to = "plant.u"
[[connections]]
from = "g1.y"
to = "g2.u"
[[connections]]
from = "plant.x"
to = "g1.u"
[record]
variables = ["plant.x"]
"""
    r = resolve(load_scenario(scenario_file(text)))
    m = Master(r)
    assert [(f, kind) for f, kind, _ in m.plan] == [
        ("plant", "get"), ("g1", "set"), ("g1", "get"), ("g2", "set"), ("g2", "get"),
        ("plant", "set")]
    res = m.run()
    k = np.arange(501)
    np.testing.assert_allclose(res.get("plant.x"), (1 - 3 * H) ** k, rtol=1e-12)


OSC = """
stop_time = 2.0
fmu_dir = "@FMU_DIR@"
[fmus.osc]
file = "Oscillator.fmu"
parameters = { u = 0.5, w = 6.0, zeta = 0.1, x0 = 0.2, v0 = -0.3 }
[record]
variables = ["osc.x", "osc.v"]
"""


def test_oscillator_matches_fmpy_simulate_fmu_and_the_analytic_solution(scenario_file, fmu_dir):
    from fmpy import simulate_fmu

    res = run(scenario_file(OSC))
    ref = simulate_fmu(str(fmu_dir / "Oscillator.fmu"), fmi_type="CoSimulation", stop_time=2.0,
                       output_interval=H, output=["x", "v"],
                       start_values={"u": 0.5, "w": 6.0, "zeta": 0.1, "x0": 0.2, "v0": -0.3})
    assert len(ref) == len(res.time)
    np.testing.assert_allclose(res.time, ref["time"], atol=1e-12)
    np.testing.assert_allclose(res.get("osc.x"), ref["x"], rtol=0, atol=1e-13)
    np.testing.assert_allclose(res.get("osc.v"), ref["v"], rtol=0, atol=1e-13)
    # x'' + 2 z w x' + w^2 x = u
    w, z, u, x0, v0 = 6.0, 0.1, 0.5, 0.2, -0.3
    xp = u / w**2
    wd = w * math.sqrt(1 - z * z)
    A = x0 - xp
    B = (v0 + z * w * A) / wd
    t = res.time
    x = xp + np.exp(-z * w * t) * (A * np.cos(wd * t) + B * np.sin(wd * t))
    np.testing.assert_allclose(res.get("osc.x"), x, atol=1e-10)


def test_record_interval_and_recorded_parameters(scenario_file):
    text = _loop(-2.0, stop=0.1, coupling="gauss-seidel").replace(
        'variables = ["plant.x", "ctrl.y", "plant.u"]',
        'variables = ["plant.x", "ctrl.k", "plant.a"]\ninterval = 30')
    res = run(scenario_file(text))
    # every 30th of 100 steps, plus the final point
    np.testing.assert_allclose(res.time, [0.0, 0.03, 0.06, 0.09, 0.1], atol=1e-15)
    np.testing.assert_array_equal(res.get("ctrl.k"), -2.0)
    np.testing.assert_array_equal(res.get("plant.a"), 0.0)
    np.testing.assert_allclose(res.get("plant.x"), (1 - 2 * H) ** np.array([0, 30, 60, 90, 100]),
                               rtol=1e-12)
    assert res.units == ["m", "1/s", "1/s"]


def test_quiet_run_prints_nothing_and_progress_goes_to_stderr(scenario_file, capsys):
    path = scenario_file(_loop(-1.0, stop=0.2, coupling="gauss-seidel"))
    run(path, quiet=True)
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    run(path, quiet=False)
    out = capsys.readouterr()
    assert out.out == "" and "100%" in out.err


# ------------------------------------------------------------------ algebraic loops


def test_algebraic_loop_names_both_fmus_and_the_variables(scenario_file):
    text = """
stop_time = 1.0
fmu_dir = "@FMU_DIR@"
[fmus.a]
file = "Oscillator.fmu"
[fmus.b]
file = "Gain.fmu"
[[connections]]
from = "a.y"
to = "b.u"
[[connections]]
from = "b.y"
to = "a.u"
"""
    path = scenario_file(text)
    with pytest.raises(AlgebraicLoopError) as ei:
        resolve(load_scenario(path))
    e = ei.value
    assert e.fmus == ["a", "b"]
    assert set(e.cycle) == {("a", "y"), ("b", "u"), ("b", "y"), ("a", "u")}
    msg = str(e)
    assert str(path) in msg and "connections" in msg
    for v in ("a.y", "b.u", "b.y", "a.u"):
        assert v in msg
    assert re.search(r"a\.y -> b\.u -> b\.y -> a\.u -> a\.y", msg)


def test_output_without_dependencies_attribute_is_direct_feedthrough(scenario_file, fmu_dir,
                                                                      tmp_path):
    # the Integrator's output x declares dependencies on its state only: no feedthrough, no loop
    text = _loop(-1.0, stop=0.1, coupling="gauss-seidel").replace("@FMU_DIR@",
                                                                          str(tmp_path))
    shutil.copy(fmu_dir / "Gain.fmu", tmp_path / "Gain.fmu")
    src = fmu_dir / "Integrator.fmu"
    with zipfile.ZipFile(src) as z:
        members = {n: z.read(n) for n in z.namelist()}
    xml = members["modelDescription.xml"].decode()
    outputs = re.search(r"<Outputs>.*?</Outputs>", xml, re.S).group(0)
    assert 'dependencies="' in outputs
    stripped = re.sub(r'\s+dependencies(Kind)?="[^"]*"', "", outputs)
    members["modelDescription.xml"] = xml.replace(outputs, stripped).encode()
    with zipfile.ZipFile(tmp_path / "Integrator.fmu", "w") as z:
        for n, data in members.items():
            z.writestr(n, data)
    p = tmp_path / "loop.toml"
    p.write_text(text)
    with pytest.raises(AlgebraicLoopError) as ei:
        resolve(load_scenario(p))
    assert ("plant", "x") in ei.value.cycle and ("ctrl", "y") in ei.value.cycle


def test_loop_detection_and_schedule_on_a_supervisor_like_graph():
    """sup.enable depends on sup.q only, sup.tau on sup.tau_c; cas.tau on cas.enable: no loop
    at the variable level although sup and cas feed each other."""
    C = lambda a, b: Connection(tuple(a.split(".")), tuple(b.split(".")), "c")  # noqa: E731
    conns = [C("plant.q", "sup.q"), C("plant.q", "cas.q"), C("sup.enable", "cas.enable"),
             C("cas.tau", "sup.tau_c"), C("sup.tau", "plant.tau")]
    ft = {"plant": {"q": frozenset()},
          "sup": {"enable": frozenset({"q"}), "tau": frozenset({"tau_c"})},
          "cas": {"tau": None}}  # None: no dependencies attribute = depends on everything
    assert find_algebraic_loop(conns, ft) is None
    plan = schedule(conns, ft, {}, ["plant", "sup", "cas"])
    done: set = set()
    for fmu, kind, names in plan:
        for n in names:
            if kind == "set":
                src = next(c.src for c in conns if c.dst == (fmu, n))
                assert ("get",) + src in done, (fmu, n)
            else:
                for c in conns:
                    if c.dst[0] == fmu and (ft[fmu][n] is None or c.dst[1] in ft[fmu][n]):
                        assert ("set",) + c.dst in done, (fmu, n)
            done.add((kind, fmu, n))
    # sup is split into two sets and two gets; cas needs one set and one get
    calls = [(f, k) for f, k, _ in plan]
    assert calls.count(("cas", "set")) == 1 and calls.count(("cas", "get")) == 1
    assert len(plan) == 8
    # and a real cycle is found: make sup.enable depend on tau_c too
    ft["sup"]["enable"] = frozenset({"q", "tau_c"})
    cyc = find_algebraic_loop(conns, ft)
    assert cyc is not None and {f for f, _ in cyc} == {"sup", "cas"}


# ------------------------------------------------------------------ FMU errors


def test_fmu_error_aborts_with_fmu_name_call_time_and_log(scenario_file):
    text = _loop(1.0, stop=1.0, coupling="gauss-seidel").replace(
        "x0 = 1.0", "x0 = 1.0, a = 1000.0")
    with pytest.raises(FmuError) as ei:
        run(scenario_file(text))
    e = ei.value
    # x = e^(1000 t) overflows near t = 709 ms (exp(709.8) ~ 1.8e308)
    assert e.fmu == "plant" and e.file == "Integrator.fmu"
    assert e.call.startswith("fmi2DoStep")
    assert 0.69 < e.time < 0.72
    assert e.status == 3
    assert any("non-finite" in m for _, _, m in e.messages)
    assert "plant" in str(e) and "fmi2DoStep" in str(e) and "non-finite" in str(e)
    # what was recorded up to the failure is kept
    assert e.partial is not None and not e.partial.complete
    assert e.partial.time[-1] == pytest.approx(e.time, abs=1.5e-3)


def test_failed_parameter_check_is_reported_at_initialization(scenario_file):
    text = _loop(1.0, stop=1.0, coupling="gauss-seidel").replace("x0 = 1.0", "b = 0.0")
    with pytest.raises(FmuError) as ei:
        run(scenario_file(text))
    e = ei.value
    assert e.fmu == "plant" and e.call == "fmi2ExitInitializationMode" and e.time == 0.0
    assert "input gain b must not be zero" in str(e)


def test_default_recording_is_every_output(scenario_file):
    text = OSC.replace('[record]\nvariables = ["osc.x", "osc.v"]\n', "")
    res = run(scenario_file(text))
    assert res.names == ["osc.v", "osc.x", "osc.y"]


def test_integer_and_boolean_values_travel_through_the_bus():
    """The Integer/Boolean path of the generated exchange, on ctypes stand-ins for FMI calls
    (the project's builder makes Real variables only)."""
    import ctypes
    from ctypes import CFUNCTYPE, POINTER, c_int, c_size_t, c_uint, c_void_p

    from cosim.master import _codegen

    FN = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)
    source = {7: 3, 8: 1}  # vr -> integer value of the "source FMU"
    received = {}

    def get_int(_c, vr, n, val):
        vrs = ctypes.cast(vr, POINTER(c_uint))
        out = ctypes.cast(val, POINTER(c_int))
        for i in range(n):
            out[i] = source[vrs[i]]
        return 0

    def set_int(_c, vr, n, val):
        vrs = ctypes.cast(vr, POINTER(c_uint))
        vals = ctypes.cast(val, POINTER(c_int))
        for i in range(n):
            received[vrs[i]] = vals[i]
        return 0

    g, s = FN(get_int), FN(set_int)
    bus = np.zeros(3)
    vr_get = (c_uint * 2)(7, 8)
    vr_set = (c_uint * 2)(21, 22)
    gbuf = np.zeros(2, dtype=np.int32)
    sbuf = np.zeros(2, dtype=np.int32)
    calls = [(2, g, 1, ctypes.addressof(vr_get), 2, gbuf.ctypes.data, np.array([1, 2]), gbuf, None,
              "get"),
             (3, s, 1, ctypes.addressof(vr_set), 2, sbuf.ctypes.data, np.array([2, 1]), sbuf, None,
              "set")]
    fn = _codegen("exchange_test", calls, bus)
    fn(0.0)
    np.testing.assert_array_equal(bus, [0.0, 3.0, 1.0])
    assert received == {21: 1, 22: 3}
    source[7] = -5
    fn(0.001)
    assert received == {21: 1, 22: -5}


def test_compress_names():
    from cosim.graph import compress

    assert compress(["q[1]", "q[2]", "q[3]", "qd[1]", "r[2]", "enable", "x[5]", "x[7]"]) == \
        ["q[1..3]", "qd[1]", "r[2]", "enable", "x[5]", "x[7]"]


def test_progress_lines_without_a_terminal():
    import io

    from cosim.progress import Progress

    buf = io.StringIO()
    p = Progress(1000, "run", stream=buf)
    for k in range(0, 1001, 50):
        p.update(k)
    p.close("done")
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("run: 0%") and lines[-2].startswith("run: 100%")
    assert len(lines) == 12 and lines[-1] == "done"
    quiet = io.StringIO()
    q = Progress(10, "x", quiet=True, stream=quiet)
    q.update(5)
    q.close("done")
    assert quiet.getvalue() == ""
