"""Scenario schema: every mistake names the file, the key and what was expected.

For each layer: a self-contained scenario, a system, a parameter set and a scenario over a
system (remove, swap, insert, overrides), each with bad input and with a run whose numbers
are checked against the exact solution x_k = (1 + k h)^k x0 of the integrator loop. Also the
seven shipped thesis scenarios: they parse and resolve against the real FMUs.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from cosim.scenario import (SCENARIO_DIR, ScenarioError, expand_name, list_scenarios,
                            load_scenario, resolve, scenario_path)

ROOT = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("COSIM_TEST_FMU_DIR", ROOT / "build" / "fmus"))

GOOD = """
name = "good"
stop_time = 1.0
fmu_dir = "@FMU_DIR@"
[fmus.plant]
file = "Integrator.fmu"
parameters = { x0 = 0.5 }
[fmus.ctrl]
file = "Gain.fmu"
[[connections]]
from = "plant.x"
to = "ctrl.u"
[[connections]]
from = "ctrl.y"
to = "plant.u"
"""


def error_of(scenario_file, text, *, resolve_too=True) -> ScenarioError:
    path = scenario_file(text)
    with pytest.raises(ScenarioError) as ei:
        s = load_scenario(path)
        if resolve_too:
            resolve(s)
    e = ei.value
    assert e.file == str(path) and str(e).startswith(f"{path}: {e.key}: ")
    return e


def test_the_good_scenario_resolves(scenario_file):
    r = resolve(load_scenario(scenario_file(GOOD)))
    assert list(r.models) == ["plant", "ctrl"]
    assert r.models["plant"].feedthrough == {"x": frozenset()}
    assert r.models["ctrl"].feedthrough == {"y": frozenset({"u"})}
    assert r.scenario.n_steps == 1000


def test_wrong_type_of_stop_time(scenario_file):
    e = error_of(scenario_file, GOOD.replace("stop_time = 1.0", 'stop_time = "ten"'),
                 resolve_too=False)
    assert e.key == "stop_time"
    assert '"ten" is a string' in e.message
    assert "positive number of seconds" in e.expected


def test_missing_stop_time_and_non_dividing_step(scenario_file):
    e = error_of(scenario_file, GOOD.replace("stop_time = 1.0", ""), resolve_too=False)
    assert e.key == "stop_time" and e.message == "missing"
    e = error_of(scenario_file, GOOD.replace("stop_time = 1.0", "stop_time = 1.0\nstep_size = 0.3"),
                 resolve_too=False)
    assert e.key == "step_size" and "divides" in e.expected


def test_unknown_top_level_key_suggests(scenario_file):
    e = error_of(scenario_file, "stoptime = 2.0\n" + GOOD, resolve_too=False)
    assert e.key == "stoptime" and e.message == "unknown key"
    assert 'did you mean "stop_time"' in e.hint


def test_top_level_key_after_a_table_gets_the_toml_hint(scenario_file):
    text = GOOD + '\ncoupling = "jacobi"\n'  # lands in [[connections]] #2
    e = error_of(scenario_file, text, resolve_too=False)
    assert e.key == "connections[2].coupling"
    assert "top-level key" in e.hint


def test_stop_time_after_a_table_is_missing_with_the_toml_hint(scenario_file):
    # the most common case of the TOML rule: stop_time below the first header is no top-level
    # key, so it is "missing"; the message says where it went (a table, an array of tables)
    hint = ("stop_time is written inside {}: in TOML a key belongs to the table above it "
            "unless written before the first [table] header")
    moved = GOOD.replace("stop_time = 1.0\n", "")
    e = error_of(scenario_file, moved.replace("[fmus.ctrl]\n", "[fmus.ctrl]\nstop_time = 1.0\n"),
                 resolve_too=False)
    assert (e.key, e.message, e.hint) == ("stop_time", "missing", hint.format("fmus.ctrl"))
    e = error_of(scenario_file, moved + "stop_time = 1.0\n", resolve_too=False)
    assert e.hint == hint.format("connections[2]")


def test_bad_coupling_suggests(scenario_file):
    e = error_of(scenario_file, 'coupling = "jacobian"\n' + GOOD, resolve_too=False)
    assert e.key == "coupling" and '"gauss-seidel", "jacobi"' in e.expected
    assert '"jacobi"' in e.hint


def test_unknown_fmu_instance_in_a_connection(scenario_file):
    e = error_of(scenario_file, GOOD.replace('to = "ctrl.u"', 'to = "ctrll.u"'),
                 resolve_too=False)
    assert e.key == "connections[1].to"
    assert "unknown FMU 'ctrll'" in e.message and "plant, ctrl" in e.expected
    assert '"ctrl"' in e.hint


def test_unknown_variable_suggests_close_matches(scenario_file):
    e = error_of(scenario_file, GOOD.replace('from = "plant.x"', 'from = "plant.xx"'))
    assert e.key == "connections[1].from"
    assert "unknown variable 'xx' of FMU 'plant'" in e.message
    assert "an output of plant (Integrator.fmu)" in e.expected
    assert e.hint == 'did you mean "x"?'


def test_output_connected_to_an_output(scenario_file):
    text = GOOD.replace('to = "ctrl.u"', 'to = "ctrl.y"').replace(
        'from = "ctrl.y"\nto = "plant.u"', 'from = "plant.x"\nto = "plant.u"')
    e = error_of(scenario_file, text)
    assert e.key == "connections[1].to"
    assert '"ctrl.y" is an output' in e.message
    assert e.expected.startswith("an input")


def test_input_connected_twice(scenario_file):
    text = GOOD + '[[connections]]\nfrom = "plant.x"\nto = "plant.u"\n'
    e = error_of(scenario_file, text, resolve_too=False)
    assert e.key == "connections[3].to"
    assert "already connected by connections[2]" in e.message
    assert e.expected == "each input connected at most once"


def test_range_lengths_must_match(scenario_file):
    e = error_of(scenario_file, GOOD.replace('from = "plant.x"', 'from = "plant.q[1..3]"'),
                 resolve_too=False)
    assert e.key == "connections[1]" and "equal length" in e.expected


def test_missing_fmu_file_hints_cosim_build(scenario_file, tmp_path):
    text = GOOD.replace('file = "Gain.fmu"', 'file = "Sensors.fmu"')
    e = error_of(scenario_file, text)
    assert e.key == "fmus.ctrl.file"
    assert "Sensors.fmu" in e.message and "does not exist" in e.message
    assert "`cosim build`" in e.hint and "fmu_dir" in e.expected


def test_unreadable_fmu_expects_fmi_2_or_3(scenario_file, tmp_path):
    import zipfile

    bad = tmp_path / "Bad.fmu"  # a zip whose modelDescription.xml fmpy's schema check refuses
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("modelDescription.xml", '<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0"/>')
    e = error_of(scenario_file, GOOD.replace('file = "Gain.fmu"', f'file = "{bad}"'))
    assert e.key == "fmus.ctrl.file" and e.message.startswith(f"{bad} is not a readable FMU: ")
    assert e.expected == "an FMI 2.0 or 3.0 Co-Simulation FMU"  # the master runs both


def test_parameter_errors(scenario_file):
    e = error_of(scenario_file, GOOD.replace("x0 = 0.5", 'x0 = "half"'))
    assert e.key == 'fmus.plant.parameters."x0"'
    assert "a number (plant.x0 is Real)" in e.expected
    e = error_of(scenario_file, GOOD.replace("x0 = 0.5", "x00 = 0.5"))
    assert e.key == 'fmus.plant.parameters."x00"' and '"x0"' in e.hint
    e = error_of(scenario_file, GOOD.replace("x0 = 0.5", "x = 0.5"))  # an output
    assert "cannot be set" in e.message and e.expected == "a parameter or an input"
    e = error_of(scenario_file, GOOD.replace("x0 = 0.5", '"x0[1..2]" = [1.0]'), resolve_too=False)
    assert e.expected == "an array of 2 values"


def test_record_and_metrics_errors(scenario_file):
    e = error_of(scenario_file, GOOD + '[record]\nvariables = ["plant.y"]\n')
    assert e.key == "record.variables[1]" and "unknown variable 'y'" in e.message
    e = error_of(scenario_file, GOOD + "[record]\ninterval = 0\n", resolve_too=False)
    assert e.key == "record.interval" and "positive integer" in e.expected
    e = error_of(scenario_file, GOOD + '[metrics]\nq = "plant.x"\n', resolve_too=False)
    assert e.key == "metrics.q" and e.expected == "9 variable(s)"
    e = error_of(scenario_file, GOOD + "[metrics]\nupright_tol = 2\n", resolve_too=False)
    assert e.key == "metrics.upright_tol" and '"upright_tolerance_deg"' in e.hint
    e = error_of(scenario_file, GOOD + "[limits]\nq_deg = [1, 2]\n", resolve_too=False)
    assert e.key == "limits.q_deg" and e.expected == "an array of 7 positive numbers"


def test_toml_syntax_error_names_the_file(scenario_file):
    e = error_of(scenario_file, "stop_time = = 1\n", resolve_too=False)
    assert e.key == "(syntax)" and "line 1" in e.message


def test_unknown_scenario_name_suggests():
    with pytest.raises(ScenarioError) as ei:
        scenario_path("thesis-stabilisation")
    assert '"thesis-stabilization"' in ei.value.hint


def test_expand_name():
    assert expand_name("q[8..9]") == ["q[8]", "q[9]"]
    assert expand_name("com[2,1..3]") == ["com[2,1]", "com[2,2]", "com[2,3]"]
    assert expand_name("phase") == ["phase"]
    with pytest.raises(ValueError):
        expand_name("q[3..1]")


# ------------------------------------------------------------------ shipped scenarios

SHIPPED = ["thesis-open-loop", "thesis-swingup", "thesis-swingup-sensors", "thesis-stabilization",
           "thesis-calibration-offsets", "thesis-experiment-gains", "thesis-experiment-friction"]


def test_the_six_thesis_scenarios_are_listed():
    listed = dict(list_scenarios())
    assert set(SHIPPED) <= set(listed)
    assert all(listed[n] and not listed[n].startswith("(unreadable") for n in SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_parses(name):
    s = load_scenario(name)
    assert s.name == name and Path(s.source) == SCENARIO_DIR / f"{name}.toml"
    assert s.step_size == 0.001 and s.coupling == "gauss-seidel" and s.fmu_dir == "build/fmus"
    assert s.limits.q_deg == (170, 120, 170, 120, 170, 120, 170)
    assert s.limits.tau_nm == (200, 200, 100, 100, 100, 30, 30)
    dsts = [c.dst for c in s.connections]
    assert len(dsts) == len(set(dsts))
    # the plant's 7 torques are driven, and the plant's states are recorded for the metrics
    assert {("plant", f"tau[{i}]") for i in range(1, 8)} <= set(dsts)
    assert [f"{f}.{v}" for f, v in s.metrics["q"]] == [f"plant.q[{i}]" for i in range(1, 10)]
    if "disturbance" in s.fmus:
        assert {("plant", "F_ext[1]"), ("plant", "F_ext[2]")} <= set(dsts)
    if name != "thesis-open-loop":
        assert s.metrics["switch"] == [("supervisor", "phase")]
        # the loop of Fig 4.2: sensors -> TVLQR, cascade, supervisor -> plant
        assert ("supervisor", "tau[1]") == next(c.src for c in s.connections
                                                if c.dst == ("plant", "tau[1]"))
        assert ("swingup", "finished") == next(c.src for c in s.connections
                                               if c.dst == ("supervisor", "finished"))


def test_thesis_numbers_in_the_scenarios():
    stab = load_scenario("thesis-stabilization")
    d = stab.fmus["disturbance"].parameters
    assert (d["t_start[1]"], d["t_start[2]"]) == (5.0, 8.0)                  # (5.3)
    assert d["duration[1]"] == 0.05 and d["F_x[1]"] == 0.1 and d["F_y[2]"] == 0.1
    assert d["F_x[2]"] == 0.0 and d["F_y[1]"] == 0.0
    assert stab.stop_time == 10.0
    assert stab.fmus["supervisor"].parameters["q_switch_max"] == pytest.approx(2 * 3.14159265 / 180)
    sens = load_scenario("thesis-swingup-sensors").fmus["sensors"].parameters
    assert sens["quantize[8]"] == sens["quantize[9]"] == 1.0 and "quantize[1]" not in sens
    assert sens["encoder_bits"] == 14 and sens["T1"] == 0.015 and sens["velocity_filter"] == 1
    off = load_scenario("thesis-calibration-offsets")
    qo = [off.fmus["sensors"].parameters[f"q_offset[{i}]"] for i in range(1, 10)]
    assert qo == pytest.approx([x * 3.141592653589793 / 180 for x in
                                (-0.2, 0.3, 0.1, -0.3, 0.2, 0.1, 0.2, 0.1, -0.2)])    # (5.8)
    assert off.fmus["supervisor"].parameters["t_force"] == 2.5
    assert off.metrics["r"][0] == ("cascade", "r_meas[1]")                      # Fig 5.8
    assert off.metrics["tool_reference"] == [("cascade", f"r_meas[{i}]") for i in (1, 2, 3)]
    # the true robot starts at q0 - q_o, so that the measured angles are (3.22) at t = 0
    plant_q0 = [off.fmus["plant"].parameters[f"q0[{i}]"] for i in range(1, 10)]
    nominal = [math.pi / 6, -math.pi / 2, -math.pi / 2, math.pi / 3, 0, math.pi / 6, math.pi / 2, math.pi, 0]
    assert [a + b for a, b in zip(plant_q0, qo)] == pytest.approx(nominal, abs=1e-15)
    exp = load_scenario("thesis-experiment-gains")
    assert exp.fmus["plant"].file == "SphericalPendulumRobotElastic.fmu"
    assert exp.fmus["swingup"].file == "SwingUpLQRExperiment.fmu"               # (6.4)
    c = exp.fmus["cascade"].parameters
    # (6.6) printed as [25 2 -4 4.8 -0.3]; in the FMU's convention -[25, 2, -4, -4.8, -0.3]
    assert [c[f"k_q8[{i}]"] for i in range(1, 6)] == [-25, -2, 4, 4.8, 0.3]
    assert [c[f"K1n[{i}]"] for i in range(1, 8)] == [1.0] * 7                   # (6.7)
    assert c["use_elastic_mass"] == 1.0 and c["use_coriolis"] == 0.0
    pl = exp.fmus["plant"].parameters
    assert pl["K_tau[1]"] == 10.0 and c["B_tilde[1]"] == pytest.approx(0.4 / 11)  # B~ = B / (1 + K_tau)
    assert "disturbance" not in load_scenario("thesis-swingup").fmus


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_against_the_fmus(name, request):
    """Every shipped scenario resolves against the real FMUs: each variable, causality, type."""
    build = BUILD if os.environ.get("COSIM_TEST_FMU_DIR") else request.getfixturevalue("project_fmus")
    r = resolve(load_scenario(name), fmu_dir=build)
    assert "plant" in r.models and not r.missing


# ------------------------------------------------------------------ layers: system, parameter set

SYSTEM = """
# a test system: the integrator under proportional feedback, x_k = (1 + k h)^k x0
name = "test-loop"
description = "integrator with a gain in the loop"
fmu_dir = "@FMU_DIR@"
[fmus.plant]
file = "Integrator.fmu"
parameters = { x0 = 0.5 }
[fmus.ctrl]
file = "Gain.fmu"
parameter_sets = ["gains.toml"]
[[connections]]
from = "plant.x"
to = "ctrl.u"
[[connections]]
from = "ctrl.y"
to = "plant.u"
[record]
variables = ["plant.x", "ctrl.y"]
[limits]
q_deg = [10, 10, 10, 10, 10, 10, 10]
"""
GAINS = """
description = "the feedback gain"
[parameters]
k = -2.0
"""
OVER = 'system = "sys.toml"\nstop_time = 1.0\n'


@pytest.fixture
def layered(scenario_file):
    """``layered(scenario, system=SYSTEM, gains=GAINS)``: writes the three files, returns the
    scenario's path (the system is sys.toml, the parameter set gains.toml beside it)."""

    def write(text: str = OVER, system: str = SYSTEM, gains: str = GAINS) -> Path:
        scenario_file(system, "sys.toml")
        scenario_file(gains, "gains.toml")
        return scenario_file(text, "scn.toml")

    return write


def layer_error(path: Path, *, resolve_too=True) -> ScenarioError:
    with pytest.raises(ScenarioError) as ei:
        s = load_scenario(path)
        if resolve_too:
            resolve(s)
    e = ei.value
    assert str(e).startswith(f"{e.file}: {e.key}: ")
    return e


def test_a_scenario_over_a_system_runs_the_system(layered):
    from cosim.master import simulate

    path = layered()
    s = load_scenario(path)
    d = path.parent
    assert s.system == str(d / "sys.toml")
    assert s.layers == [str(d / "sys.toml"), str(d / "gains.toml"), str(path)]
    assert s.fmus["ctrl"].parameters == {"k": -2.0} and s.fmus["plant"].parameters == {"x0": 0.5}
    assert s.limits.q_deg == (10,) * 7 and s.limits.source == "system [limits]"
    res = simulate(resolve(s))
    n = np.arange(1001)
    np.testing.assert_allclose(res.get("plant.x"), 0.5 * (1 - 2.0 * 0.001) ** n, rtol=1e-12)
    # the scenario's value wins over the parameter set, which wins over nothing
    s2 = load_scenario(layered(OVER + "[fmus.ctrl]\nparameters = { k = -1.0 }\n"
                                      "[fmus.plant]\nparameters = { x0 = 2.0 }\n"))
    res2 = simulate(resolve(s2))
    np.testing.assert_allclose(res2.get("plant.x"), 2.0 * (1 - 0.001) ** n, rtol=1e-12)
    assert s2.fmus["ctrl"].parameter_files["k"] == str(d / "scn.toml")


def test_insert_a_component_between_two_others(layered):
    from cosim.master import simulate

    text = OVER + """
[fmus.amp]
file = "Gain.fmu"
parameters = { k = 3.0 }
[[insert]]
fmu = "amp"
between = ["plant", "ctrl"]
input = "amp.u"
output = "amp.y"
"""
    s = load_scenario(layered(text))
    assert [str(c) for c in s.connections] == ["ctrl.y -> plant.u", "plant.x -> amp.u",
                                               "amp.y -> ctrl.u"]
    res = simulate(resolve(s))
    n = np.arange(1001)  # u = k_ctrl k_amp x = -6 x
    np.testing.assert_allclose(res.get("plant.x"), 0.5 * (1 - 6.0 * 0.001) ** n, rtol=1e-12)
    # the same by naming the cut input
    s_at = load_scenario(layered(text.replace('between = ["plant", "ctrl"]', 'at = "ctrl.u"')))
    assert [str(c) for c in s_at.connections] == [str(c) for c in s.connections]


def test_remove_a_component_and_rewire(layered):
    text = OVER + """remove = ["ctrl"]
[[connections]]
from = "plant.x"
to = "plant.u"
"""
    s = load_scenario(layered(text))
    assert list(s.fmus) == ["plant"] and [str(c) for c in s.connections] == ["plant.x -> plant.u"]
    assert [f"{f}.{v}" for (f, v), _ in s.record] == ["plant.x"]  # ctrl.y went with ctrl


def test_swap_keeps_or_drops_the_system_parameters(layered):
    path = layered(OVER + '[fmus.ctrl]\nfile = "Oscillator.fmu"\n')
    e = layer_error(path)  # Gain's k from the parameter set does not exist in the Oscillator
    assert e.file == str(path.parent / "gains.toml") and e.key == 'parameters."k"'
    assert "unknown variable 'k' of FMU 'ctrl' (Oscillator.fmu)" in e.message
    assert "swapped by " + str(path) + ": fmus.ctrl.file" in e.hint
    assert "inherit_parameters = false" in e.hint
    r = resolve(load_scenario(layered(OVER + '[fmus.ctrl]\nfile = "Oscillator.fmu"\n'
                                             "inherit_parameters = false\n")))
    assert r.models["ctrl"].md.modelName == "Oscillator" and r.scenario.fmus["ctrl"].parameters == {}


def test_swapped_component_without_a_recorded_variable_of_the_system(layered):
    system = SYSTEM.replace('variables = ["plant.x", "ctrl.y"]', 'variables = ["plant.x", "ctrl.c"]')
    r = resolve(load_scenario(layered(OVER + '[fmus.ctrl]\nfile = "Oscillator.fmu"\n'
                                             "inherit_parameters = false\n", system=system)))
    assert [f"{f}.{v}" for (f, v), _ in r.scenario.record] == ["plant.x"]
    assert len(r.notes) == 1 and "ctrl is Oscillator.fmu" in r.notes[0] and "has no c" in r.notes[0]
    assert r.to_dict()["notes"] == r.notes
    # the scenario's own record of a missing variable is still an error, naming the scenario
    path = layered(OVER + '[fmus.ctrl]\nfile = "Oscillator.fmu"\ninherit_parameters = false\n'
                          '[record]\nvariables = ["ctrl.kk"]\n', system=system)
    e = layer_error(path)
    assert e.file == str(path) and e.key == "record.variables[1]"


def test_swap_to_an_fmu_without_the_connected_variables(layered):
    path = layered(OVER + '[fmus.plant]\nfile = "Gain.fmu"\ninherit_parameters = false\n')
    e = layer_error(path)
    assert e.file == str(path.parent / "sys.toml") and e.key == "connections[1].from"
    assert "unknown variable 'x' of FMU 'plant'" in e.message
    assert "swapped by" in e.hint and "inputs u, outputs x" in e.hint


# --- bad input in the system layer


def test_unknown_system_name_suggests(layered):
    e = layer_error(layered(OVER.replace('"sys.toml"', '"sip-lop"')), resolve_too=False)
    assert e.key == "system" and "no such system 'sip-lop'" in e.message
    assert '"sip-loop"' in e.hint and "sip-loop" in e.expected
    e = layer_error(layered(OVER.replace('"sys.toml"', '"nope.toml"')), resolve_too=False)
    assert e.key == "system" and "does not exist" in e.message


def test_system_syntax_and_unknown_key(layered):
    path = layered(system="fmu_dir = = 1\n")
    e = layer_error(path, resolve_too=False)
    assert e.file == str(path.parent / "sys.toml") and e.key == "(syntax)"
    e = layer_error(layered(system="stop_time = 3.0\n" + SYSTEM), resolve_too=False)
    assert e.file.endswith("sys.toml") and e.key == "stop_time" and e.message == "unknown key"
    assert "belongs in a scenario" in e.hint
    e = layer_error(layered(system="fmudir = 'x'\n" + SYSTEM), resolve_too=False)
    assert e.key == "fmudir" and '"fmu_dir"' in e.hint


def test_system_connection_errors_name_the_system(layered):
    e = layer_error(layered(system=SYSTEM.replace('to = "ctrl.u"', 'to = "ctrll.u"')),
                    resolve_too=False)
    assert e.file.endswith("sys.toml") and e.key == "connections[1].to"
    assert "unknown FMU 'ctrll'" in e.message and '"ctrl"' in e.hint
    e = layer_error(layered(system=SYSTEM.replace('from = "plant.x"', 'from = "plant.xx"')))
    assert e.file.endswith("sys.toml") and e.key == "connections[1].from"
    assert e.hint == 'did you mean "x"?'


def test_array_length_is_named(layered, scenario_file):
    # issue 10 item 13: "[170, 120] is an array; expected an array of 7"
    e = layer_error(layered(system=SYSTEM.replace("q_deg = [10, 10, 10, 10, 10, 10, 10]",
                                                  "q_deg = [170, 120]")), resolve_too=False)
    assert e.file.endswith("sys.toml") and e.key == "limits.q_deg"
    assert e.message == "[170, 120] is an array of 2 entries"
    assert e.expected == "an array of 7 positive numbers"
    e = error_of(scenario_file, GOOD + "[limits]\nq_deg = [170, 120]\n", resolve_too=False)
    assert str(e).endswith("limits.q_deg: [170, 120] is an array of 2 entries; expected an "
                           "array of 7 positive numbers")


# --- bad input in the parameter-set layer


def test_unknown_parameter_set_names_the_file_that_names_it(layered):
    path = layered(system=SYSTEM.replace('["gains.toml"]', '["gainz.toml"]'))
    e = layer_error(path, resolve_too=False)
    assert e.file == str(path.parent / "sys.toml") and e.key == "fmus.ctrl.parameter_sets[1]"
    assert "gainz.toml" in e.message and "does not exist" in e.message
    e = layer_error(layered(system=SYSTEM.replace('["gains.toml"]', '["experiment-gain"]')),
                    resolve_too=False)
    assert e.key == "fmus.ctrl.parameter_sets[1]" and '"experiment-gains"' in e.hint


def test_parameter_set_schema_errors_name_the_set(layered):
    path = layered(gains=GAINS.replace("[parameters]", "[parameter]"))
    e = layer_error(path, resolve_too=False)
    assert e.file == str(path.parent / "gains.toml") and e.key == "parameter"
    assert '"parameters"' in e.hint
    e = layer_error(layered(gains=GAINS.replace("k = -2.0", '"k[1..2]" = [1.0]')), resolve_too=False)
    assert e.file.endswith("gains.toml") and e.key == 'parameters."k[1..2]"'
    assert e.message == "[1.0] is an array of 1 entry" and e.expected == "an array of 2 values"


def test_parameter_set_values_checked_against_the_fmu(layered):
    e = layer_error(layered(gains=GAINS.replace("k = -2.0", "kk = -2.0")))
    assert e.file.endswith("gains.toml") and e.key == 'parameters."kk"'
    assert "unknown variable 'kk' of FMU 'ctrl' (Gain.fmu)" in e.message and '"k"' in e.hint
    e = layer_error(layered(gains=GAINS.replace("k = -2.0", 'k = "two"')))
    assert e.file.endswith("gains.toml") and "a number (ctrl.k is Real)" in e.expected


# --- bad input in the scenario layer over a system


def test_scenario_overlay_errors(layered):
    path = layered(OVER + 'remove = ["ctl"]\n')
    e = layer_error(path, resolve_too=False)
    assert e.file == str(path) and e.key == "remove[1]" and '"ctrl"' in e.hint
    e = layer_error(layered(OVER + "[fmus.ctrll]\nparameters = { k = 1.0 }\n"), resolve_too=False)
    assert e.key == "fmus.ctrll.file" and e.message == "missing"
    assert "no instance 'ctrll'" in e.hint and '"ctrl"' in e.hint
    e = layer_error(layered(OVER + '[[connections]]\nfrom = "plant.x"\nto = "plant.u"\n'),
                    resolve_too=False)
    assert e.key == "connections[1].to" and e.file == str(path)
    assert f"already connected by connections[2] of {path.parent / 'sys.toml'}" in e.message
    assert "[[insert]]" in e.hint
    e = layer_error(layered(OVER + "[metrics]\nswitch = false\n"), resolve_too=False)
    assert e.key == "metrics.switch" and "removes a metric of the system" in e.message
    e = layer_error(layered(OVER + '[record]\nexclude = ["plant.u"]\n'), resolve_too=False)
    assert e.key == "record.exclude[1]" and "not recorded" in e.message
    e = layer_error(layered(OVER + "[fmus.plant]\nparameters = { x00 = 1.0 }\n"))
    assert e.file == str(path) and e.key == 'fmus.plant.parameters."x00"' and '"x0"' in e.hint
    e = layer_error(layered(OVER + 'remove = ["ctrl"]\n[fmus.ctrl]\nparameters = { k = 1.0 }\n'),
                    resolve_too=False)
    assert e.key == "fmus.ctrl" and "'ctrl' is removed by remove[1]" in e.message
    e = layer_error(layered(OVER + "[fmus.plant]\ninherit_parameters = 0\n"), resolve_too=False)
    assert e.key == "fmus.plant.inherit_parameters" and e.expected == "true or false"


def test_insert_errors(layered):
    base = OVER + '[fmus.amp]\nfile = "Gain.fmu"\n[[insert]]\nfmu = "amp"\ninput = "amp.u"\noutput = "amp.y"\n'
    e = layer_error(layered(base + 'between = ["ctrl", "ctrl"]\n'), resolve_too=False)
    assert e.key == "insert[1].between" and "no connection goes from ctrl to ctrl" in e.message
    e = layer_error(layered(base), resolve_too=False)
    assert e.key == "insert[1]" and "exactly one of between, at" in e.message
    e = layer_error(layered(base.replace('fmu = "amp"', 'fmu = "ctrl"') + 'at = "ctrl.u"\n'),
                    resolve_too=False)
    assert e.key == "insert[1].fmu" and "not a new instance" in e.message
    e = layer_error(layered(base.replace('input = "amp.u"', 'input = "plant.u"') + 'at = "ctrl.u"\n'),
                    resolve_too=False)
    assert e.key == "insert[1].input" and "plant.u is not a variable of amp" in e.message
    e = layer_error(layered(base.replace('input = "amp.u"', 'input = ["amp.u", "amp.c"]')
                            + 'at = "ctrl.u"\n'), resolve_too=False)
    assert e.key == "insert[1].input" and "names 2 variable(s) for 1 cut connection(s)" in e.message
    e = layer_error(layered(base.replace('output = "amp.y"', 'output = "amp.yy"') + 'at = "ctrl.u"\n'))
    assert e.key == "insert[1].from" and e.file.endswith("scn.toml")
    assert "unknown variable 'yy' of FMU 'amp'" in e.message and e.hint == 'did you mean "y"?'
    e = layer_error(layered('stop_time = 1.0\nremove = ["x"]\n'), resolve_too=False)
    assert e.key == "remove" and e.message == "needs a system"


LOOP_SYSTEM = """
fmu_dir = "@FMU_DIR@"
[fmus.a]
file = "Oscillator.fmu"
[fmus.b]
file = "Gain.fmu"
[[connections]]
from = "a.y"
to = "b.u"
"""


def test_algebraic_loops_name_the_files(layered):
    from cosim.scenario import AlgebraicLoopError

    # the loop entirely in the system: the system file and its two connections
    path = layered(system=LOOP_SYSTEM + '[[connections]]\nfrom = "b.y"\nto = "a.u"\n')
    with pytest.raises(AlgebraicLoopError) as ei:
        resolve(load_scenario(path))
    e = ei.value
    assert e.file == str(path.parent / "sys.toml") and e.key == "connections[1], connections[2]"
    assert e.fmus == ["a", "b"] and "a.y -> b.u -> b.y -> a.u -> a.y" in str(e)
    # closed by the scenario: the scenario file, and each connection with its file
    path = layered(OVER + '[[connections]]\nfrom = "b.y"\nto = "a.u"\n', system=LOOP_SYSTEM)
    with pytest.raises(AlgebraicLoopError) as ei:
        resolve(load_scenario(path))
    e = ei.value
    assert e.file == str(path)
    assert e.key == (f"connections (connections[1] of {path.parent / 'sys.toml'}; "
                     f"connections[1] of {path})")


def test_extends_a_scenario(layered, scenario_file):
    from cosim.master import simulate

    layered(OVER + "[fmus.ctrl]\nparameters = { k = -1.0 }\n")          # scn.toml: k = -1
    top = scenario_file('extends = "scn.toml"\nname = "top"\n'
                        "[fmus.plant]\nparameters = { x0 = 2.0 }\n", "top.toml")
    s = load_scenario(top)
    d = top.parent
    assert s.name == "top" and s.stop_time == 1.0 and s.system == str(d / "sys.toml")
    assert s.layers == [str(d / n) for n in ("sys.toml", "gains.toml", "scn.toml", "top.toml")]
    res = simulate(resolve(s))
    np.testing.assert_allclose(res.get("plant.x"), 2.0 * (1 - 0.001) ** np.arange(1001), rtol=1e-12)
    e = layer_error(scenario_file('extends = "scn.toml"\nsystem = "sys.toml"\n', "top.toml"),
                    resolve_too=False)
    assert e.key == "extends" and "together with system" in e.message
    e = layer_error(scenario_file('extends = "thesis-stabilisation"\n', "top.toml"),
                    resolve_too=False)
    assert e.key == "extends" and '"thesis-stabilization"' in e.hint
    scenario_file('extends = "b.toml"\nstop_time = 1.0\n', "a.toml")
    e = layer_error(scenario_file('extends = "a.toml"\n', "b.toml"), resolve_too=False)
    assert e.key == "extends" and "extends itself" in e.message and "b.toml -> a.toml" in e.message
    e = layer_error(scenario_file('extends = "scn.toml"\n[fmus.ctrl]\nparameters = { kk = 1.0 }\n',
                                  "top.toml"))
    assert e.file == str(d / "top.toml") and e.key == 'fmus.ctrl.parameters."kk"'
