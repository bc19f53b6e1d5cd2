"""``cosim export SCENARIO --ssp OUT.ssp [--fuse a,b,c]``: the system as an SSP 1.0 package,
and the reader behind ``cosim run OUT.ssp``.

The package holds

- ``SystemStructure.ssd``: one Component per FMU instance (``resources/<file>.fmu``) with
  Connectors (every connected input, every connected or recorded output; type and unit),
  the scenario's Connections, the Units, and the DefaultExperiment (start, stop, and the
  step as OSP libcosim's ``osp:FixedStepAlgorithm`` annotation);
- ``resources/<instance>.ssv``: every parameter value of every component (the scenario's
  value where it sets one, else the FMU's start value) and the start values the scenario
  sets for inputs, bound to the component by a ParameterBinding;
- with ``--fuse``: the listed components as one fused FMU (:mod:`cosim.export.fused`),
  ``resources/<name>.fmu``, so that a Jacobi-stepping engine (libcosim's fixed-step
  algorithm, ``fmpy.ssp.simulate_ssp``) sees one feedthrough hop instead of three.

Every XML file is validated against the SSP 1.0 schemas that fmpy ships
(``fmpy/ssp/schema``) before anything is written; an invalid package is never written.

What the SSD cannot express (recorded variables, metrics, limits, coupling) travels in an
annotation of type ``org.sip-cosim.scenario`` (JSON), which :func:`load_ssp` reads back into
a :class:`~cosim.scenario.Scenario`; a foreign SSP without it gets our defaults.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from fmu_build.units import SI_BASE, base_unit

from ..resolve import ResolvedScenario, resolve
from ..scenario import METRIC_SIGNALS, SIGNAL_SETTINGS, Scenario, ScenarioError, scenario_from_dict
from ..scenario_schema import _is_refs
from .common import EXPORT_TOOL, ExportError, atomic_zip, check_output

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "sip": "urn:sip-cosim:scenario",
}
SCENARIO_ANNOTATION = "org.sip-cosim.scenario"
OSP_ANNOTATION = "com.opensimulationplatform"
FMU_TYPE = "application/x-fmu-sharedlibrary"


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def schema(name: str) -> etree.XMLSchema:
    """One of the SSP 1.0 schemas shipped with fmpy (``SystemStructureDescription.xsd``...)."""
    import fmpy

    return etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "ssp" / "schema" / name))


def validate_xml(root: etree._Element, schema_name: str, what: str) -> None:
    sch = schema(schema_name)
    if not sch.validate(root):
        errors = "\n  ".join(f"line {e.line}: {e.message}" for e in list(sch.error_log)[:10])
        raise ExportError(f"{what} does not validate against the SSP 1.0 schema "
                          f"{schema_name} (nothing written):\n  {errors}")


# ------------------------------------------------------------------ writing


def _type_element(parent, var, unit: str | None):
    t = "Integer" if var.type == "Enumeration" else var.type
    el = etree.SubElement(parent, _q(f"ssc:{t}"))
    if t == "Real" and unit:
        el.set("unit", unit)
    return el


def _parameter_set(resolved: ResolvedScenario, inst: str) -> etree._Element:
    """Every parameter of ``inst`` with the value the scenario runs it with."""
    s = resolved.scenario
    spec = s.fmus[inst]
    info = resolved.models[inst]
    root = etree.Element(_q("ssv:ParameterSet"), nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]})
    root.set("version", "1.0")
    root.set("name", inst)
    params = etree.SubElement(root, _q("ssv:Parameters"))
    names = [n for n, v in info.variables.items() if v.causality == "parameter"]
    names += [n for n in spec.parameters if n not in names]  # input start values
    for n in names:
        var = info.variables[n]
        if n in spec.parameters:
            val = spec.parameters[n]
        elif var.start is not None:
            val = var.start
        else:
            continue
        t = "Integer" if var.type == "Enumeration" else var.type
        p = etree.SubElement(params, _q("ssv:Parameter"))
        p.set("name", n)
        el = etree.SubElement(p, _q(f"ssv:{t}"))
        if t == "Real":
            el.set("value", repr(float(val)))
        elif t == "Integer":
            el.set("value", str(int(val)))
        elif t == "Boolean":
            el.set("value", "true" if (val in (True, "true", "1", 1)) else "false")
        else:
            el.set("value", str(val))
    return root


def _signal(refs: list[tuple[str, str]], key: str) -> str:
    """``[("plant", "q[1]"), ...]`` -> ``"plant.q[1..9]"`` (the scenario-file form)."""
    from ..graph import compress

    fmus = {f for f, _ in refs}
    parts = compress([v for _, v in refs])
    if len(fmus) != 1 or len(parts) != 1:
        raise ExportError(f"metrics.{key}: {len(refs)} variables that are not one vector of one "
                          "FMU cannot be written back as a scenario signal")
    return f"{refs[0][0]}.{parts[0]}"


def _scenario_annotation(s: Scenario) -> str:
    """What the SSD cannot hold, in scenario-file form (JSON)."""
    signals = {k: _signal(val, k) for k, val in s.metrics.items() if k in METRIC_SIGNALS}
    settings = {k: (_signal(v, k) if k in SIGNAL_SETTINGS and _is_refs(v) else v)
                for k, v in s.metrics.items() if k not in METRIC_SIGNALS}
    from ..limits import LIMIT_KEYS

    lim = {k: v for k, v in s.limits.as_dict().items() if k in LIMIT_KEYS}
    return json.dumps({
        "name": s.name, "description": s.description, "coupling": s.coupling,
        "step_size": s.step_size,
        "record": {"variables": [f"{f}.{v}" for (f, v), _ in s.record],
                   "interval": s.record_interval},
        "metrics": {**signals, **settings}, "limits": lim,
    }, indent=1)


def system_structure(resolved: ResolvedScenario, sources: dict[str, str]) -> etree._Element:
    """The SSD of a resolved scenario; ``sources``: instance -> ``resources/<file>.fmu``."""
    s = resolved.scenario
    root = etree.Element(_q("ssd:SystemStructureDescription"),
                         nsmap=NS)  # all on the root: libcosim reads xmlns attributes as content
    root.set("version", "1.0")
    root.set("name", s.name)
    root.set("generationTool", f"{EXPORT_TOOL} (SSP of {s.name})")
    if s.description:
        root.set("description", s.description)
    system = etree.SubElement(root, _q("ssd:System"))
    system.set("name", s.name)
    elements = etree.SubElement(system, _q("ssd:Elements"))
    connected_in = {c.dst for c in s.connections}
    wanted_out = {c.src for c in s.connections} | {r for r, _ in s.record}
    from ..scenario import metric_refs

    wanted_out |= set(metric_refs(s.metrics))
    units: set[str] = set()
    for inst, info in resolved.models.items():
        comp = etree.SubElement(elements, _q("ssd:Component"))
        comp.set("name", inst)
        comp.set("type", FMU_TYPE)
        comp.set("source", sources[inst])
        conns = etree.SubElement(comp, _q("ssd:Connectors"))
        for vname, var in info.variables.items():
            kind = var.causality
            if not ((kind == "input" and (inst, vname) in connected_in)
                    or (kind == "output" and (inst, vname) in wanted_out)):
                continue  # fmpy's SSP engine needs every declared input to be connected
            c = etree.SubElement(conns, _q("ssd:Connector"))
            c.set("name", vname)
            c.set("kind", kind)
            unit = resolved.unit(inst, vname)
            _type_element(c, var, unit)
            if unit and var.type == "Real":
                units.add(unit)
        if not len(conns):
            comp.remove(conns)
        pb = etree.SubElement(etree.SubElement(comp, _q("ssd:ParameterBindings")),
                              _q("ssd:ParameterBinding"))
        pb.set("type", "application/x-ssp-parameter-set")
        pb.set("source", f"resources/{inst}.ssv")
    if s.connections:
        cs = etree.SubElement(system, _q("ssd:Connections"))
        for cn in s.connections:
            e = etree.SubElement(cs, _q("ssd:Connection"))
            e.set("startElement", cn.src[0])
            e.set("startConnector", cn.src[1])
            e.set("endElement", cn.dst[0])
            e.set("endConnector", cn.dst[1])
    if units:
        us = etree.SubElement(root, _q("ssd:Units"))
        for name in sorted(units):
            u = etree.SubElement(us, _q("ssc:Unit"))
            u.set("name", name)
            b = etree.SubElement(u, _q("ssc:BaseUnit"))
            base = base_unit(name)
            if base is not None:
                exps, factor = base
                for k in SI_BASE:
                    if exps.get(k):
                        b.set(k, str(exps[k]))
                if factor != 1.0:
                    b.set("factor", repr(factor))
    de = etree.SubElement(root, _q("ssd:DefaultExperiment"))
    de.set("startTime", repr(float(s.start_time)))
    de.set("stopTime", repr(float(s.stop_time)))
    ann = etree.SubElement(etree.SubElement(de, _q("ssd:Annotations")), _q("ssc:Annotation"))
    ann.set("type", OSP_ANNOTATION)
    alg = etree.SubElement(ann, _q("osp:Algorithm"))
    etree.SubElement(alg, _q("osp:FixedStepAlgorithm")).set("baseStepSize", repr(s.step_size))
    top = etree.SubElement(etree.SubElement(root, _q("ssd:Annotations")), _q("ssc:Annotation"))
    top.set("type", SCENARIO_ANNOTATION)
    etree.SubElement(top, _q("sip:Scenario")).text = _scenario_annotation(s)
    return root


def build_ssp(resolved: ResolvedScenario, out: Path, *, fuse: list[str] | None = None,
              fused_name: str = "controller", fused_fmu: Path | None = None) -> Path:
    """Write the SSP of ``resolved`` (with the components ``fuse`` fused) to ``out``;
    ``fused_fmu``: an FMU already built by :func:`~cosim.export.fused.build_fused` from
    exactly ``fuse`` (else it is built here)."""
    from .fused import build_fused
    from .system import fused_system

    out = check_output(Path(out), "SystemStructure.ssd", "SSP")
    with tempfile.TemporaryDirectory(prefix=".ssp-", dir=out.parent) as tmp:
        if fuse:
            if len(fuse) < 2:
                raise ExportError(f"--fuse {','.join(fuse)}: name at least two components")
            fmu = Path(tmp) / f"{fused_name}.fmu"
            if fused_fmu is None:
                build_fused(resolved, fmu, only=fuse)
            else:
                import shutil

                shutil.copyfile(fused_fmu, fmu)
            system = fused_system(resolved.scenario, fmu, fuse, fused_name)
            # the other components from where the scenario was resolved (--fmu-dir)
            fmus = {n: (sp if n == fused_name else dataclasses.replace(
                sp, file=str(resolved.fmu_paths[n].resolve()))) for n, sp in system.fmus.items()}
            resolved = resolve(dataclasses.replace(system, fmus=fmus))
        sources: dict[str, str] = {}
        files: dict[str, bytes] = {}
        by_path: dict[Path, str] = {}
        for inst, path in resolved.fmu_paths.items():
            key = Path(path).resolve()
            if key not in by_path:
                name = Path(path).name
                while f"resources/{name}" in files:
                    name = f"{inst}_{name}"
                by_path[key] = f"resources/{name}"
                files[by_path[key]] = key.read_bytes()
            sources[inst] = by_path[key]
        ssd = system_structure(resolved, sources)
        validate_xml(ssd, "SystemStructureDescription.xsd", "SystemStructure.ssd")
        for inst in resolved.models:
            ssv = _parameter_set(resolved, inst)
            validate_xml(ssv, "SystemStructureParameterValues.xsd", f"resources/{inst}.ssv")
            files[f"resources/{inst}.ssv"] = etree.tostring(ssv, xml_declaration=True,
                                                            encoding="UTF-8", pretty_print=True)
        files["SystemStructure.ssd"] = etree.tostring(ssd, xml_declaration=True,
                                                      encoding="UTF-8", pretty_print=True)
        atomic_zip(out, files)
    return out


# ------------------------------------------------------------------ reading back


def extract_ssp(path: Path) -> Path:
    """The SSP unpacked into a cache folder named by its content hash (reused)."""
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    user = os.getuid() if hasattr(os, "getuid") else 0
    dest = Path(tempfile.gettempdir()) / f"cosim-ssp-{user}" / digest
    if not (dest / "SystemStructure.ssd").is_file():
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{digest}-", dir=dest.parent))
        with zipfile.ZipFile(path) as zf:
            for n in zf.namelist():  # no member outside the folder
                if n.startswith("/") or ".." in Path(n).parts:
                    raise ScenarioError(str(path), n, "unsafe member path in the SSP archive")
            zf.extractall(tmp)
        try:
            os.replace(tmp, dest)
        except OSError:  # extracted concurrently by another process
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
    return dest


def _ssv_values(path: Path, where: str) -> dict:
    root = etree.parse(str(path)).getroot()
    validate_or_raise(root, "SystemStructureParameterValues.xsd", where)
    vals = {}
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        for t in ("Real", "Integer", "Boolean", "String"):
            el = p.find(f"ssv:{t}", NS)
            if el is None:
                continue
            v = el.get("value")
            vals[p.get("name")] = (float(v) if t == "Real" else int(v) if t == "Integer"
                                   else v in ("true", "1") if t == "Boolean" else v)
    return vals


def validate_or_raise(root, schema_name: str, where: str) -> None:
    sch = schema(schema_name)
    if not sch.validate(root):
        e = sch.error_log[0]
        raise ScenarioError(where, f"line {e.line}", e.message,
                            f"XML valid against the SSP 1.0 schema {schema_name}")


def load_ssp(path: str | Path) -> Scenario:
    """The scenario of an SSP package (ours or another tool's, SSP 1.0, FMU components)."""
    path = Path(path)
    src = str(path)
    try:
        folder = extract_ssp(path)
    except (OSError, zipfile.BadZipFile) as e:
        raise ScenarioError(src, "(file)", f"not a readable SSP archive: {e}",
                            "a zip with SystemStructure.ssd") from None
    ssd_path = folder / "SystemStructure.ssd"
    if not ssd_path.is_file():
        raise ScenarioError(src, "SystemStructure.ssd", "missing", "an SSP 1.0 package")
    root = etree.parse(str(ssd_path)).getroot()
    validate_or_raise(root, "SystemStructureDescription.xsd", f"{src}: SystemStructure.ssd")
    data: dict = {}
    for ann in root.findall("ssd:Annotations/ssc:Annotation", NS):
        if ann.get("type") == SCENARIO_ANNOTATION:
            el = ann.find("sip:Scenario", NS)
            data = json.loads(el.text) if el is not None and el.text else {}
    system = root.find("ssd:System", NS)
    fmus: dict = {}
    for comp in system.findall("ssd:Elements/ssd:Component", NS):
        name = comp.get("name")
        if comp.get("type", FMU_TYPE) != FMU_TYPE:
            raise ScenarioError(src, f"Component {name}", f"type {comp.get('type')}",
                                f"{FMU_TYPE} (an FMU)")
        params = {}
        for pb in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if pb.get("source"):
                params.update(_ssv_values(folder / pb.get("source"),
                                          f"{src}: {pb.get('source')}"))
            for ps in pb.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
                tmp = etree.ElementTree(ps)
                f = folder / f".inline-{name}.ssv"
                tmp.write(str(f))
                params.update(_ssv_values(f, f"{src}: Component {name} ParameterValues"))
        fmus[name] = {"file": str((folder / comp.get("source")).resolve())}
        if params:
            fmus[name]["parameters"] = params
    conns = [{"from": f"{c.get('startElement')}.{c.get('startConnector')}",
              "to": f"{c.get('endElement')}.{c.get('endConnector')}"}
             for c in system.findall("ssd:Connections/ssd:Connection", NS)]
    de = root.find("ssd:DefaultExperiment", NS)
    step = data.get("step_size")
    if de is not None:
        for b in de.findall(".//osp:FixedStepAlgorithm", NS):
            step = step or float(b.get("baseStepSize"))
    scen = {
        "name": data.get("name", root.get("name") or path.stem),
        "description": data.get("description", root.get("description") or ""),
        "start_time": float(de.get("startTime", 0.0)) if de is not None else 0.0,
        "stop_time": float(de.get("stopTime")) if de is not None and de.get("stopTime")
        else 1.0,
        "step_size": step or 0.001,
        "coupling": data.get("coupling", "gauss-seidel"),
        "fmu_dir": str(folder),
        "fmus": fmus, "connections": conns,
    }
    for k in ("record", "metrics", "limits"):
        if data.get(k):
            scen[k] = data[k]
    return scenario_from_dict(scen, source=src, text="", default_name=path.stem)


# ------------------------------------------------------------------ for fmpy


def fmpy_parameter_set(ssp: str | Path):
    """The SSP's parameter bindings as one fmpy ``ParameterSet`` ("<component>.<variable>"),
    for ``fmpy.ssp.simulate_ssp(..., parameter_set=...)``: fmpy 0.3 reads ParameterBindings
    but does not apply them."""
    from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd

    ssd = read_ssd(str(ssp))
    out = ParameterSet(name="bindings")
    for comp in find_components(ssd.system):
        for b in comp.parameterBindings:
            for ps in b.parameterValues:
                for p in ps.parameters:
                    q = Parameter(name=f"{comp.name}.{p.name}")
                    q.type, q.value = p.type, p.value
                    if p.type == "Boolean":
                        # fmpy 0.3 sets a Boolean as `value != 0.0`, so the SSD's literal
                        # "false" would become true ("TODO: convert literals" in fmpy)
                        q.value = str(p.value).lower() in ("true", "1")
                    out.parameters.append(q)
    return out


# ------------------------------------------------------------------ in OSP libcosim


def run_libcosim_ssp(ssp: str | Path, *, stop_time: float | None = None,
                     log_level: str = "WARNING"):
    """Run the SSP in libcosim as libcosim loads it (``CosimExecution.from_ssp_file``: its
    components, connections, parameter bindings and step) and record what the scenario
    records; a :class:`cosim.master.SimulationResult` comparable row by row with our master's
    ``jacobi`` run (see :mod:`cosim.interop` for the mapping)."""
    return _SspRun(Path(ssp), stop_time=stop_time, log_level=log_level).run()


def _ssp_run_class():
    from ..interop import NS as NANO
    from ..interop import LibcosimError, LibcosimRun, _last_error

    class SspRun(LibcosimRun):
        """LibcosimRun whose execution comes from the SSP instead of being assembled."""

        def __init__(self, ssp: Path, *, stop_time=None, log_level="WARNING"):
            import time

            from libcosimpy.CosimExecution import CosimExecution
            from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

            t0 = time.perf_counter()
            resolved = resolve(load_ssp(ssp))
            s = resolved.scenario
            self.resolved, self.scenario = resolved, s
            self.h_ns = int(round(s.step_size * NANO))
            log_output_level(getattr(CosimLogLevel, log_level))
            try:
                self.execution = ex = CosimExecution.from_ssp_file(str(ssp),
                                                                   step_size=self.h_ns)
            except AssertionError:
                raise LibcosimError(f"libcosim cannot load {ssp}: {_last_error()}") from None
            self.index = {i.name.decode(): i.index for i in ex.slave_infos()}
            self.conn_src = {c.dst: c.src for c in s.connections}
            self._observe(None, "source", stop_time)
            self.setup_seconds = time.perf_counter() - t0

    return SspRun


def _SspRun(ssp: Path, **kw):  # noqa: N802 - a class made on demand (libcosimpy is optional)
    return _ssp_run_class()(ssp, **kw)
