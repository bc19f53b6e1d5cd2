"""modelDescription.xml (FMI 2.0) of the plant and the controller FMUs, rendered from the
component's compiled variable table (:func:`fmu_build.contract.variable_table`): value
references, kinds, types, causality, variability, units, bounds and starts come from there,
the same table that becomes ``rt_variables`` in model.c, so the XML and the runtime cannot
disagree about what a value reference is.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import casadi as ca

from .codegen import column
from .contract import Component, VariableRow, variable_table
from .units import SI_BASE, base_unit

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


def vrs(table: list[VariableRow], kind: str) -> list[int]:
    """The value references of one kind, in index order."""
    return [r.vr for r in table if r.kind == kind]


def model_description(defn: Component, ident: str, c_files: list[str],
                      table: list[VariableRow] | None = None) -> str:
    """FMI 2.0 modelDescription.xml: plants Model Exchange + Co-Simulation (RK4 step
    ``h_int`` a parameter), controllers Co-Simulation (sample time ``Ts`` a parameter)."""
    table = table or variable_table(defn)
    sv = [_variable(r) for r in table]
    units = [r.unit for r in table]
    files = _source_files_xml(c_files)
    if defn.continuous:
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
        return _xml_document(defn, interfaces, units, STEP_SIZE, sv, _continuous_structure(defn, table))
    interfaces = f"""  <CoSimulation modelIdentifier="{ident}" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false" canNotUseMemoryManagementFunctions="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0">
{files}
  </CoSimulation>"""
    ts = table[-1].start
    return _xml_document(defn, interfaces, units, ts, sv, _discrete_structure(defn, table))


def _variable(r: VariableRow) -> str:
    attrs = f' causality="{r.causality}" variability="{r.variability}"'
    if r.initial:
        attrs += f' initial="{r.initial}"'
    if r.type == "Real":
        typed = _unit_attr(r.unit) + _bounds_attr(r)
        if r.derivative_of is not None:
            typed += f' derivative="{r.derivative_of + 1}"'
    elif r.type == "Integer":
        typed = _bounds_attr(r, integer=True)
    else:
        typed = ""
    if r.start is not None:
        typed += f' start="{_start_text(r)}"'
    return _scalar(r.name, r.vr, r.description, attrs, typed, r.type)


def _start_text(r: VariableRow) -> str:
    if r.type == "Boolean":
        return "true" if r.start else "false"
    if r.type == "Integer":
        return str(int(r.start))
    return repr(float(r.start))


def _continuous_structure(defn: Component, table: list[VariableRow]) -> str:
    x, u, p = defn.x, defn.u, defn.p
    X, DX, U, Y, P = (vrs(table, k) for k in ("state", "derivative", "input", "output", "parameter"))
    xdot, y, x0 = column(defn.xdot), column(defn.y), column(defn.x0)
    xu_index = [v + 1 for v in X + U]
    up_index = [v + 1 for v in U + P]
    up = ca.vertcat(u, p)
    xu = ca.vertcat(x, u)
    y_deps = _deps(y, xu, xu_index)
    dx_deps = _deps(xdot, xu, xu_index)
    # at initialization the knowns are the inputs and the parameters; x = x0(p)
    x_init = _deps(x0, up, up_index)
    dx_init = _deps(ca.substitute(xdot, x, x0), up, up_index)
    y_init = _deps(ca.substitute(y, x, x0), up, up_index)

    outputs = [(X[i] + 1, [X[i] + 1]) for i, o in enumerate(defn.state_is_output) if o]
    outputs += [(Y[i] + 1, y_deps[i]) for i in range(len(Y))]
    init = [(X[i] + 1, x_init[i]) for i in range(len(X))]
    init += [(DX[i] + 1, dx_init[i]) for i in range(len(DX))]
    init += [(Y[i] + 1, y_init[i]) for i in range(len(Y))]
    parts = ["  <ModelStructure>"]
    for tag, items in (
        ("Outputs", sorted(outputs)),
        ("Derivatives", [(DX[i] + 1, dx_deps[i]) for i in range(len(DX))]),
        ("InitialUnknowns", sorted(init)),
    ):
        if items:
            parts += [f"    <{tag}>", *[_unknown(i, d) for i, d in items], f"    </{tag}>"]
    parts.append("  </ModelStructure>")
    return "\n".join(parts)


def _discrete_structure(defn: Component, table: list[VariableRow]) -> str:
    U, Y, P = (vrs(table, k) for k in ("input", "output", "parameter"))
    u_index = [v + 1 for v in U]
    up_index = [v + 1 for v in U + P]
    y = column(defn.y)
    y_deps = _deps(y, defn.u, u_index)
    y_init = _deps(ca.substitute(y, defn.x, column(defn.x0)), ca.vertcat(defn.u, defn.p),
                   up_index)
    structure = ["  <ModelStructure>"]
    if Y:
        structure += ["    <Outputs>", *[_unknown(r + 1, d) for r, d in zip(Y, y_deps)],
                      "    </Outputs>", "    <InitialUnknowns>",
                      *[_unknown(r + 1, d) for r, d in zip(Y, y_init)], "    </InitialUnknowns>"]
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


def _scalar(name: str, vr: int, desc: str, attrs: str, real: str, type_: str = "Real") -> str:
    d = f" description={quoteattr(desc)}" if desc else ""
    return (
        f"    <ScalarVariable name={quoteattr(name)} valueReference=\"{vr}\"{d}{attrs}>\n"
        f"      <{type_}{real}/>\n    </ScalarVariable>"
    )


def _bounds_attr(v, integer: bool = False) -> str:
    """min/max of a variable; for a parameter the FMU checks the same bounds (checks.Range)."""
    fmt = (lambda x: str(int(x))) if integer else (lambda x: repr(float(x)))
    out = f' min="{fmt(v.min)}"' if v.min is not None else ""
    return out + (f' max="{fmt(v.max)}"' if v.max is not None else "")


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
