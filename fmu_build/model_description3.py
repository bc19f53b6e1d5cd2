"""modelDescription.xml (FMI 3.0) of the plant and controller FMUs, from the FMI 2.0 one.

One variable table, two renderings: :mod:`fmu_build.model_description` computes the
variables (names, value references, causality, variability, units, min/max, starts,
descriptions) and the dependency structure once; this module re-renders that document in the
FMI 3.0 schema, so the two versions cannot drift apart. The value references are the same in
both versions (the runtime's layout, ``rt_classify``), so one core serves both API layers.

What changes from FMI 2.0 to 3.0 here:
- ``ScalarVariable``/``Real`` -> ``Float64`` (every variable of the models is a Real today);
  ``derivative`` and the ModelStructure refer to value references instead of 1-based indices;
- ``ModelStructure``: ``Output``/``ContinuousStateDerivative``/``InitialUnknown`` elements;
- ``guid`` -> ``instantiationToken``; no ``numberOfEventIndicators``; capability flags renamed
  (``canGetAndSetFMUState``, ``needsCompletedIntegratorStep``, ``hasEventMode``...);
- no ``SourceFiles``: FMI 3 lists them in ``sources/buildDescription.xml`` (:func:`build_description`).

Vector families such as ``q[1]``..``q[9]`` stay scalar variables with the same names, not FMI 3
array variables: an array variable has ONE value reference and FMI 3 dependencies are between
whole variables, so (a) the importer-visible value references would differ from FMI 2's (the
master and the scenarios address variables by name, but the runtime's vr layout is shared), and
(b) the ModelStructure would lose the per-entry sparsity (each ``der(dq[i])`` would depend on
all of ``tau`` and ``q``), which importers use for Jacobian colouring.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from xml.sax.saxutils import quoteattr

# FMI 2 attribute -> FMI 3 attribute of the interface elements (None: dropped)
_INTERFACE_ATTRS = {
    "modelIdentifier": "modelIdentifier",
    "canGetAndSetFMUstate": "canGetAndSetFMUState",
    "canSerializeFMUstate": "canSerializeFMUState",
    "providesDirectionalDerivative": "providesDirectionalDerivatives",
    "canHandleVariableCommunicationStepSize": "canHandleVariableCommunicationStepSize",
    "maxOutputDerivativeOrder": "maxOutputDerivativeOrder",
    "completedIntegratorStepNotNeeded": None,  # -> needsCompletedIntegratorStep (inverted)
    "canNotUseMemoryManagementFunctions": None,  # FMI 3 has no memory callbacks
    "canInterpolateInputs": None,
}
_VAR_ATTRS = ("name", "valueReference", "description", "causality", "variability", "initial")
_REAL_ATTRS = ("unit", "min", "max", "start")


def fmi3_model_description(fmi2_xml: str, table=None) -> str:
    """The FMI 3.0 modelDescription.xml with the same variables, value references, units,
    bounds, starts and dependencies as ``fmi2_xml`` (whose ``@GUID@`` placeholder is kept).

    ``table``: the compiled variable table (:func:`fmu_build.contract.variable_table`) the XML
    was rendered from; with :data:`TYPED` its ``type`` column gives each variable's FMI 3 type
    (Float64, Int32, Boolean), else every variable is a Float64 (Booleans 0/1)."""
    root = ET.fromstring(fmi2_xml.encode())
    out = ['<?xml version="1.0" encoding="UTF-8"?>', "<fmiModelDescription", '  fmiVersion="3.0"']
    for a2, a3 in (("modelName", "modelName"), ("guid", "instantiationToken"),
                   ("description", "description"), ("generationTool", "generationTool"),
                   ("variableNamingConvention", "variableNamingConvention")):
        if a2 in root.attrib:
            out.append(f"  {a3}={quoteattr(root.attrib[a2])}")
    out[-1] += ">"
    for tag in ("ModelExchange", "CoSimulation"):
        el = root.find(tag)
        if el is not None:
            out.append(_interface(tag, el))
    units = root.find("UnitDefinitions")
    if units is not None:
        out.append(_copy(units, "  "))
    out.append(_copy(root.find("LogCategories"), "  ").replace("status fmi2", "status fmi3"))
    de = root.find("DefaultExperiment")
    if de is not None:
        out.append(_copy(de, "  "))
    variables = root.find("ModelVariables").findall("ScalarVariable")
    vr_of_index = {i + 1: v.attrib["valueReference"] for i, v in enumerate(variables)}
    out.append("  <ModelVariables>")
    types = {str(r.vr): r.type for r in table} if table is not None else {}
    out += [_float64(v, vr_of_index, types.get(v.attrib["valueReference"], "Real")) for v in variables]
    out.append("  </ModelVariables>")
    out.append(_structure(root.find("ModelStructure"), vr_of_index))
    out.append("</fmiModelDescription>")
    return "\n".join(out) + "\n"


def build_description(ident: str, c_files: list[str]) -> str:
    """sources/buildDescription.xml: how to compile the shipped sources (FMI 3.0, 2.4.7)."""
    files = "\n".join(f"      <SourceFile name={quoteattr(f)}/>" for f in c_files)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier={quoteattr(ident)}>
    <SourceFileSet language="C99">
{files}
    </SourceFileSet>
    <Library name="m"/>
  </BuildConfiguration>
</fmiBuildDescription>
"""


def _interface(tag: str, el: ET.Element) -> str:
    attrs = []
    for a2, value in el.attrib.items():
        a3 = _INTERFACE_ATTRS.get(a2, a2)
        if a3:
            attrs.append(f"{a3}={quoteattr(value)}")
    if tag == "ModelExchange":
        needs = el.attrib.get("completedIntegratorStepNotNeeded") != "true"
        attrs.append(f'needsCompletedIntegratorStep="{str(needs).lower()}"')
    else:  # no events, no intermediate update, no early return (fmi3.c refuses eventModeUsed)
        attrs += ['hasEventMode="false"', 'providesIntermediateUpdate="false"',
                  'mightReturnEarlyFromDoStep="false"']
    attrs.append('providesAdjointDerivatives="false"')
    return f"  <{tag} {' '.join(attrs)}/>"


def _copy(el: ET.Element, indent: str) -> str:
    """An element whose schema is the same in FMI 2 and 3 (units, categories, experiment)."""
    ET.indent(el, space="  ", level=len(indent) // 2)
    return indent + ET.tostring(el, encoding="unicode").rstrip()


_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
# False until fmi3.c reads and writes Int32/Boolean variables through the variable table's
# type column (rt_var_type, as fmi2.c does): until then the FMI 3 FMUs declare every variable,
# flags included, as Float64 (0.0 / 1.0), which is what fmi3Get/SetFloat64 serve today.
TYPED = False


def _float64(v: ET.Element, vr_of_index: dict[int, str], type_: str = "Real") -> str:
    real = v.find(type_)
    if real is None:
        raise ValueError(f"variable {v.attrib['name']}: no {type_} element in the FMI 2 description")
    attrs = [f"{a}={quoteattr(v.attrib[a])}" for a in _VAR_ATTRS if a in v.attrib]
    typed = dict(real.attrib)
    if not TYPED and type_ != "Real":  # a flag or count served as a Float64
        if "start" in typed:
            x = typed["start"]
            typed["start"] = {"true": "1.0", "false": "0.0"}[x] if x in ("true", "false") else repr(float(x))
        for b in ("min", "max"):
            if b in typed:
                typed[b] = repr(float(typed[b]))
        type_ = "Real"
    attrs += [f"{a}={quoteattr(typed[a])}" for a in _REAL_ATTRS if a in typed]
    if "derivative" in real.attrib:  # FMI 2: index of the state; FMI 3: its value reference
        attrs.append(f'derivative="{vr_of_index[int(real.attrib["derivative"])]}"')
    return f"    <{_FMI3_TYPE[type_]} {' '.join(attrs)}/>"


def _structure(ms: ET.Element, vr_of_index: dict[int, str]) -> str:
    lines = ["  <ModelStructure>"]
    for tag2, tag3 in (("Outputs", "Output"), ("Derivatives", "ContinuousStateDerivative"),
                       ("InitialUnknowns", "InitialUnknown")):
        group = ms.find(tag2)
        if group is None:
            continue
        for u in group.findall("Unknown"):
            vr = vr_of_index[int(u.attrib["index"])]
            deps = u.attrib.get("dependencies", "").split()
            attrs = f'valueReference="{vr}"'
            attrs += f' dependencies="{" ".join(vr_of_index[int(d)] for d in deps)}"'
            if "dependenciesKind" in u.attrib:
                attrs += f" dependenciesKind={quoteattr(u.attrib['dependenciesKind'])}"
            lines.append(f"    <{tag3} {attrs}/>")
    lines.append("  </ModelStructure>")
    return "\n".join(lines)
