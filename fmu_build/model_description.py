"""modelDescription.xml (FMI 2.0) of the plant and the controller FMUs.

Value references (mirrored by ``rt_classify`` in runtime.c): 0 time, then the states,
their derivatives, inputs, outputs, parameters and finally the CS step ``h_int``
(controllers: no derivatives, and the sample time ``Ts`` last).
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import casadi as ca

from .codegen import column
from .definition import ContinuousDefinition, DiscreteDefinition
from .units import SI_BASE, base_unit, derivative_unit

BUILDER_VERSION = "1"  # the generationTool attribute; also part of every build stamp
STEP_SIZE = 0.001
LOG_CATEGORIES = [
    ("logEvents", "Mode changes and instantiation"),
    ("logStatusWarning", "Messages with status fmi2Warning"),
    ("logStatusDiscard", "Messages with status fmi2Discard"),
    ("logStatusError", "Messages with status fmi2Error: bad calls, bad values, failed checks"),
    ("logStatusFatal", "Messages with status fmi2Fatal"),
    ("logAll", "All messages"),
]


# ------------------------------------------------------------------ value references


@dataclass(frozen=True)
class Layout:
    """Value reference of every variable, in ModelVariables order (index = vr + 1)."""

    x: list[int]
    dx: list[int]
    u: list[int]
    y: list[int]
    p: list[int]
    step: int


def value_references(nx: int, nu: int, ny: int, np_: int, *, n_der: int | None = None) -> Layout:
    """The runtime's fixed value-reference layout for the given sizes."""
    n_der = nx if n_der is None else n_der
    b = 1
    blocks = []
    for n in (nx, n_der, nu, ny, np_):
        blocks.append(list(range(b, b + n)))
        b += n
    return Layout(*blocks, step=b)


# ------------------------------------------------------------------ plants


def continuous_model_description(
    defn: ContinuousDefinition, ident: str, L: Layout, h_int: float, c_files: list[str]
) -> str:
    """Model Exchange and Co-Simulation, with the internal RK4 step ``h_int`` a parameter."""
    sv = [
        _scalar("time", 0, "Simulation time", ' causality="independent" variability="continuous"',
                ' unit="s"')
    ]
    units = ["s"]
    for i, v in enumerate(defn.states):
        caus = "output" if defn.state_is_output[i] else "local"
        sv.append(_scalar(v.name, L.x[i], v.description,
                          f' causality="{caus}" variability="continuous" initial="calculated"',
                          _unit_attr(v.unit)))
        units.append(v.unit)
    for i, v in enumerate(defn.states):
        du = derivative_unit(v.unit)
        sv.append(_scalar(f"der({v.name})", L.dx[i], f"Time derivative of {v.name}",
                          ' causality="local" variability="continuous" initial="calculated"',
                          f"{_unit_attr(du)} derivative=\"{L.x[i] + 1}\""))
        units.append(du)
    for i, v in enumerate(defn.inputs):
        start = v.start if v.start is not None else 0.0
        sv.append(_scalar(v.name, L.u[i], v.description,
                          ' causality="input" variability="continuous"',
                          f'{_unit_attr(v.unit)} start="{start!r}"'))
        units.append(v.unit)
    for i, v in enumerate(defn.outputs):
        sv.append(_scalar(v.name, L.y[i], v.description,
                          ' causality="output" variability="continuous" initial="calculated"',
                          _unit_attr(v.unit)))
        units.append(v.unit)
    for i, v in enumerate(defn.parameters):
        sv.append(_scalar(v.name, L.p[i], v.description,
                          ' causality="parameter" variability="fixed" initial="exact"',
                          f'{_unit_attr(v.unit)}{_bounds_attr(v)} start="{float(v.start)!r}"'))
        units.append(v.unit)
    sv.append(_scalar("h_int", L.step, "Internal fixed step of the Co-Simulation RK4 integrator",
                      ' causality="parameter" variability="fixed" initial="exact"',
                      f' unit="s" start="{h_int!r}"'))
    files = _source_files_xml(c_files)
    common = (
        f'modelIdentifier="{ident}" canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
        'providesDirectionalDerivative="true" canNotUseMemoryManagementFunctions="false"'
    )
    interfaces = f"""  <ModelExchange {common} completedIntegratorStepNotNeeded="true">
{files}
  </ModelExchange>
  <CoSimulation {common} canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0">
{files}
  </CoSimulation>"""
    return _xml_document(defn, interfaces, units, STEP_SIZE, sv, _continuous_structure(defn, L))


def _continuous_structure(defn: ContinuousDefinition, L: Layout) -> str:
    x, u, p = defn.x, defn.u, defn.p
    xdot, y, x0 = column(defn.xdot), column(defn.y), column(defn.x0)
    xu_index = [v + 1 for v in L.x + L.u]
    up_index = [v + 1 for v in L.u + L.p]
    up = ca.vertcat(u, p)
    xu = ca.vertcat(x, u)
    y_deps = _deps(y, xu, xu_index)
    dx_deps = _deps(xdot, xu, xu_index)
    # at initialization the knowns are the inputs and the parameters; x = x0(p)
    x_init = _deps(x0, up, up_index)
    dx_init = _deps(ca.substitute(xdot, x, x0), up, up_index)
    y_init = _deps(ca.substitute(y, x, x0), up, up_index)

    outputs = [(L.x[i] + 1, [L.x[i] + 1]) for i, o in enumerate(defn.state_is_output) if o]
    outputs += [(L.y[i] + 1, y_deps[i]) for i in range(len(L.y))]
    init = [(L.x[i] + 1, x_init[i]) for i in range(len(L.x))]
    init += [(L.dx[i] + 1, dx_init[i]) for i in range(len(L.dx))]
    init += [(L.y[i] + 1, y_init[i]) for i in range(len(L.y))]
    parts = ["  <ModelStructure>"]
    for tag, items in (
        ("Outputs", sorted(outputs)),
        ("Derivatives", [(L.dx[i] + 1, dx_deps[i]) for i in range(len(L.dx))]),
        ("InitialUnknowns", sorted(init)),
    ):
        if items:
            parts += [f"    <{tag}>", *[_unknown(i, d) for i, d in items], f"    </{tag}>"]
    parts.append("  </ModelStructure>")
    return "\n".join(parts)


# ------------------------------------------------------------------ controllers


def discrete_model_description(
    defn: DiscreteDefinition, ident: str, L: Layout, ts: float, c_files: list[str]
) -> str:
    """Co-Simulation only, with the sample time ``Ts`` a parameter."""
    sv = [_scalar("time", 0, "Simulation time",
                  ' causality="independent" variability="continuous"', ' unit="s"')]
    units = ["s"]
    groups = [
        (defn.states, L.x, ' causality="local" variability="discrete" initial="calculated"', None),
        (defn.inputs, L.u, ' causality="input" variability="continuous"', "input"),
        # sampled: the outputs change only at the sample instants (held in between)
        (defn.outputs, L.y, ' causality="output" variability="discrete" initial="calculated"',
         None),
        (defn.parameters, L.p, ' causality="parameter" variability="fixed" initial="exact"',
         "param"),
    ]
    for vars_, vr, attrs, start in groups:
        for v, r in zip(vars_, vr):
            real = _unit_attr(v.unit) + _bounds_attr(v)
            if start:
                real += f' start="{float(v.start if v.start is not None else 0.0)!r}"'
            sv.append(_scalar(v.name, r, v.description, attrs, real))
            units.append(v.unit)
    sv.append(_scalar("Ts", L.step, "Sample time; communication steps must be multiples of it",
                      ' causality="parameter" variability="fixed" initial="exact"',
                      f' unit="s" start="{ts!r}"'))
    interfaces = f"""  <CoSimulation modelIdentifier="{ident}" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false" canNotUseMemoryManagementFunctions="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0">
{_source_files_xml(c_files)}
  </CoSimulation>"""
    return _xml_document(defn, interfaces, units, ts, sv, _discrete_structure(defn, L))


def _discrete_structure(defn: DiscreteDefinition, L: Layout) -> str:
    u_index = [v + 1 for v in L.u]
    up_index = [v + 1 for v in L.u + L.p]
    y = column(defn.y)
    y_deps = _deps(y, defn.u, u_index)
    y_init = _deps(ca.substitute(y, defn.xd, column(defn.xd0)), ca.vertcat(defn.u, defn.p),
                   up_index)
    structure = ["  <ModelStructure>"]
    if L.y:
        structure += ["    <Outputs>", *[_unknown(r + 1, d) for r, d in zip(L.y, y_deps)],
                      "    </Outputs>", "    <InitialUnknowns>",
                      *[_unknown(r + 1, d) for r, d in zip(L.y, y_init)], "    </InitialUnknowns>"]
    structure.append("  </ModelStructure>")
    return "\n".join(structure)


# ------------------------------------------------------------------ shared pieces


def _deps(expr: ca.SX, wrt: ca.SX, index_of: list[int]) -> list[list[int]]:
    """For each entry of expr, the ModelVariables indices (1-based) of wrt it depends on."""
    n = expr.numel()
    rows: list[list[int]] = [[] for _ in range(n)]
    if n == 0 or wrt.numel() == 0:
        return rows
    r, c = ca.jacobian_sparsity(expr, wrt).get_triplet()
    for i, j in zip(r, c):
        rows[i].append(index_of[j])
    return [sorted(set(d)) for d in rows]


def _unknown(index: int, deps: list[int]) -> str:
    d = " ".join(map(str, deps))
    kind = " ".join(["dependent"] * len(deps))
    return f'      <Unknown index="{index}" dependencies="{d}" dependenciesKind="{kind}"/>'


def _scalar(name: str, vr: int, desc: str, attrs: str, real: str) -> str:
    d = f" description={quoteattr(desc)}" if desc else ""
    return (
        f"    <ScalarVariable name={quoteattr(name)} valueReference=\"{vr}\"{d}{attrs}>\n"
        f"      <Real{real}/>\n    </ScalarVariable>"
    )


def _bounds_attr(v) -> str:
    """min/max of a parameter; the FMU checks the same bounds (definition.bound_checks)."""
    out = f' min="{float(v.min)!r}"' if v.min is not None else ""
    return out + (f' max="{float(v.max)!r}"' if v.max is not None else "")


def _unit_attr(unit: str) -> str:
    return f" unit={quoteattr(unit)}" if unit else ""


def _unit_definitions(units: list[str]) -> str:
    lines = ["  <UnitDefinitions>"]
    for name in sorted(set(u for u in units if u)):
        base = base_unit(name)
        if base is None:
            lines.append(f"    <Unit name={quoteattr(name)}/>")
            continue
        exps, factor = base
        attrs = "".join(f' {b}="{exps[b]}"' for b in SI_BASE if b in exps)
        if factor != 1.0:
            attrs += f' factor="{factor!r}"'
        lines.append(f"    <Unit name={quoteattr(name)}><BaseUnit{attrs}/></Unit>")
    lines.append("  </UnitDefinitions>")
    return "\n".join(lines) if len(lines) > 2 else ""


def _source_files_xml(c_files: list[str]) -> str:
    rows = "\n".join(f'      <File name="{f}"/>' for f in c_files)
    return f"    <SourceFiles>\n{rows}\n    </SourceFiles>"


def _xml_document(defn, interfaces: str, units: list[str], step_size: float, variables: list[str],
                  structure: str) -> str:
    """modelDescription.xml around the interface elements (shared by plants and controllers)."""
    cats = "\n".join(
        f"    <Category name={quoteattr(n)} description={quoteattr(d)}/>" for n, d in LOG_CATEGORIES
    )
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName={quoteattr(defn.name)}
  guid="@GUID@"
  description={quoteattr(defn.description)}
  generationTool="sip-cosim fmu_build {BUILDER_VERSION}"
  variableNamingConvention="structured"
  numberOfEventIndicators="0">
{interfaces}
{_unit_definitions(units)}
  <LogCategories>
{cats}
  </LogCategories>
  <DefaultExperiment startTime="0" stepSize="{step_size!r}"/>
  <ModelVariables>
{chr(10).join(variables)}
  </ModelVariables>
{structure}
</fmiModelDescription>
"""
