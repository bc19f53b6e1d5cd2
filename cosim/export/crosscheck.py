"""Reference results inside the FMUs (FMI-LS-REF) and the FMI Cross-Check vendor layout.

``cosim export --cross-check DIR`` (:func:`export_cross_check`) writes the project's FMI 2.0
FMUs as the FMI Cross-Check rules (4.1, 9.1.4-9.1.5) ask an exporting tool to publish them::

    DIR/fmus/2.0/{cs,me}/linux64/sip-cosim/<version>/<Model>/
        <Model>.fmu        the built FMU plus extra/org.fmi-standard.fmi-ls-ref/ (below)
        <Model>_ref.csv    reference result (<= 10 outputs, the cross-check's CSV rules)
        <Model>_in.csv     input signals (all but Disturbance and the fused loop have inputs)
        <Model>_ref.opt    StartTime, StopTime, StepSize, RelTol, OutputIntervalLength
        <Model>_cc.sh      the FMU Compliance Checker call of rule 9.1.2 (with _in.csv)
        <Model>_cc.log     its output, when ``fmuCheck.linux64`` (or ``fmuCheck``) is on PATH
        ReadMe.txt         the experiment, how it was made, how to reproduce it

and every FMU there carries the same reference per the layered standard FMI-LS-REF
(1.0.0-alpha.1): ``extra/org.fmi-standard.fmi-ls-ref/fmi-ls-manifest.xml`` (root
``fmiReferences``) names one MA-HS-Experiments file ``experiments.xml`` (role
``experiment/validation``) whose ``TransientExperiment`` points at ``<Model>_in.csv``
(Stimuli) and ``<Model>_ref.csv`` (References) beside it. FMI 2.0 has no layered standards;
``extra/`` is ignored by FMI 2.0 importers, so the FMI 2.0 FMUs carry the same folder.

The experiments (stated in each ReadMe and in ``experiments.xml``):

- **plants** (Co-Simulation and Model Exchange): open loop from the FMU's start state, every
  input at its start value (zero torque, zero force) for 1 s, the FMU's default parameters;
  the reference is our master's run of the Co-Simulation FMU (its internal RK4 at ``h_int``),
  against which an importer's own Model Exchange solver is checked;
- **controllers**: the default scenario (``thesis-stabilization``) for 1 s with that FMU in
  its slot at its *default* parameters (the importer sees only those); the FMUs of this
  project's variants (``OWN_SCENARIO``: the fast and smooth swing-ups, the cost-to-go supervisor, the
  null-space cascade, the two impairments of protocol 2) in the shipped scenario that plugs
  them in; the inputs the master
  fed it at every 1 ms step are ``_in.csv``, its outputs ``_ref.csv``. Disturbance (no inputs)
  runs the whole 10 s, to include its pulses;
- **the fused loop** (``SipLoop``, Co-Simulation): ``cosim export thesis-stabilization --fmu``
  with the scenario's parameters as start values, no inputs, 10 s; the reference is `cosim
  run`'s, equal to the fused FMU's bit for bit.

1 s, because fmpy's ``simulate_fmu`` (which the cross-check calls) doubles the communication
step until a run has at most 1000 steps: up to 1 s the controllers are stepped at their
Ts = 1 ms, as in the reference. The fused FMU steps its components at Ts inside any multiple
of Ts, so it runs 10 s.

Why here and not in ``cosim build``: a controller's reference needs the whole loop (every
FMU of the scenario) and a run, so it cannot be made per FMU from its own inputs, and it
would make every rebuild of one FMU re-run the others; the build stays as fast as before
(about 2 s when nothing changed) and the FMUs in ``build/fmus`` are unchanged (no GUID or
hash moves). The export makes all references in one pass (about 15 s for the 21 separate
FMUs on this 2-core machine, plus compiling the fused FMU) and is the command that
reproduces them. ``--fmi 3`` adds the FMI 3.0 builds with the same references under
``fmus/3.0/{cs,me}/x86_64-linux/`` (a mirror of the 2.0 layout; the rules have none).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .common import ExportError

TOOL_NAME = "sip-cosim"
LS_REF = "org.fmi-standard.fmi-ls-ref"
LS_REF_VERSION = "1.0.0-alpha.1"
LS_NS = "http://fmi-standard.org/fmi-ls-manifest"
EXPERIMENTS_NS = "http://modelica.org/HSExperiments1/HSExperiments"
DEFAULT_SCENARIO = "thesis-stabilization"
PLANT_STOP_TIME = 1.0
CONTROLLER_STOP_TIME = 1.0
MAX_CSV_BYTES = 950_000      # the rules: a CSV file must not be larger than 1 MB
MAX_REF_COLUMNS = 10         # the rules: "at most 10 of the important variables"

# a controller FMU -> its slot in the default scenario's system (sip-loop)
CONTROLLER_SLOTS = {
    "Sensors": "sensors", "SwingUpLQR": "swingup", "SwingUpLQRExperiment": "swingup",
    "CascadeStabilizer": "cascade", "Supervisor": "supervisor", "Disturbance": "disturbance",
    "SwingUpLQRFast": "swingup", "SwingUpLQRSmooth": "swingup", "SwingUpLQRSmoothLag": "swingup",
    "SupervisorCostToGo": "supervisor",
    "CascadeStabilizerNullspace": "cascade",
    "MeasurementImpairment": "impair_meas", "TorqueImpairment": "impair_tau",
}
# the FMUs of this project's variants run in the shipped scenario that plugs them in (their
# slot, or their connections, are not in the default scenario's system); the others in the
# scenario given to the export (default thesis-stabilization)
OWN_SCENARIO = {
    "SwingUpLQRFast": "fast-swingup",                  # docs/physical-limit.md
    "SwingUpLQRSmooth": "smooth-swingup",              # docs/physical-limit.md
    "SwingUpLQRSmoothLag": "smooth-lag-swingup-sensors",  # docs/physical-limit.md (the sensors on)
    "SupervisorCostToGo": "handover-swingup-sensors",  # docs/handover.md (needs qd_meas)
    "CascadeStabilizerNullspace": "nullspace-posture",  # docs/nullspace.md
    "MeasurementImpairment": "score-impaired",          # docs/score.md, protocol 2
    "TorqueImpairment": "score-impaired",
}
PLANTS = ("SphericalPendulumRobot", "SphericalPendulumRobotElastic",
          "SphericalPendulumRobotQuasiStatic", "SphericalPendulumCartesian")
FUSED_NAME = "SipLoop"
# inputs held constant in a plant's open-loop experiment (else every input at its start
# value): the Cartesian pendulum starts hanging at rest, so zero acceleration would leave it
# there; 1 m/s^2 along x0 (assumed: an experiment that moves it) swings it up a few degrees
CONSTANT_INPUTS = {"SphericalPendulumCartesian": {"rdd[1]": 1.0}}


@dataclass
class Reference:
    """One stated experiment of one FMU and its result."""

    model: str                        # <Model>: the FMU file's stem (the folder's name)
    fmu: Path                         # the FMU the experiment ran on
    fmi_types: tuple[str, ...]        # ("cs", "me") or ("cs",)
    stop_time: float
    step_size: float                  # the communication step of the reference run
    time: np.ndarray
    outputs: dict[str, np.ndarray]    # reference columns (outputs of the FMU)
    inputs: dict[str, np.ndarray] = field(default_factory=dict)  # every input, at `time`
    experiment: str = ""              # one paragraph: what was run
    booleans: frozenset = frozenset()  # names written as 0/1
    # controllers: the outputs the master recorded in the loop, and the replay's outputs at
    # t_k after the inputs of t_k (equal to them when the replay reproduces the loop)
    ref_stride: int = 1               # _ref.csv holds every ref_stride-th instant
    loop_outputs: dict[str, np.ndarray] | None = None
    replay_before: dict[str, np.ndarray] | None = None


# ------------------------------------------------------------------ CSV and files


def _fmt(v: float, digits: int | None) -> str:
    v = float(v)
    return repr(v) if digits is None else f"{v:.{digits}g}"


def csv_text(time: np.ndarray, columns: dict[str, np.ndarray], booleans=frozenset(),
             max_bytes: int = MAX_CSV_BYTES) -> str:
    """The cross-check's CSV (Appendix B): quoted names, time first, numbers as C literals,
    Booleans 0/1, at most ``max_bytes`` (round-trip digits, fewer only if needed)."""
    names = list(columns)
    head = ",".join(f'"{n}"' for n in ["time"] + names)
    for digits in (None, 15, 12, 10, 9):
        rows = [head]
        for k, t in enumerate(time):
            cells = [_fmt(t, 12)]
            for n in names:
                v = columns[n][k]
                cells.append(str(int(round(v))) if n in booleans else _fmt(v, digits))
            rows.append(",".join(cells))
        text = "\n".join(rows) + "\n"
        if len(text) <= max_bytes:
            return text
    raise ExportError(f"a CSV of {len(time)} rows x {len(names) + 1} columns does not fit the "
                      f"cross-check's 1 MB even with 9 digits")


def ref_opt_text(ref: Reference) -> str:
    return (f"StartTime,0.0\nStopTime,{ref.stop_time!r}\nStepSize,{ref.step_size!r}\n"
            f"RelTol,0.0001\nOutputIntervalLength,{ref.step_size * ref.ref_stride!r}\n")


def _xml(s: str) -> str:
    return (s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .replace('"', "&quot;"))


def ls_ref_files(ref: Reference) -> dict[str, bytes]:
    """``extra/org.fmi-standard.fmi-ls-ref/``: the manifest, the experiment, its CSVs."""
    base = f"extra/{LS_REF}/"
    m = ref.model
    stimuli = (f'\n    <Stimuli source="{m}_in.csv" type="text/csv"/>' if ref.inputs else "")
    experiments = f"""<?xml version="1.0" encoding="UTF-8"?>
<Experiments xmlns="{EXPERIMENTS_NS}" name="{m}"
    description="Reference experiment of {m}, made by `cosim export --cross-check`">
  <TransientExperiment name="reference" description="{_xml(ref.experiment)}"
      startTime="0.0" stopTime="{ref.stop_time!r}" stepSize="{ref.step_size!r}">{stimuli}
    <References source="{m}_ref.csv" type="text/csv"/>
  </TransientExperiment>
</Experiments>
"""
    manifest = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiReferences
    xmlns:fmi-ls="{LS_NS}"
    fmi-ls:fmi-ls-name="{LS_REF}"
    fmi-ls:fmi-ls-version="{LS_REF_VERSION}"
    fmi-ls:fmi-ls-description="Layered Standard providing information on related files included in an FMU.">
  <Related type="application/x-ma-hs-experiments" source="experiments.xml"
      role="experiment/validation" description="{_xml(ref.experiment)}"/>
</fmiReferences>
"""
    files = {base + "fmi-ls-manifest.xml": manifest.encode(),
             base + "experiments.xml": experiments.encode(),
             base + f"{m}_ref.csv": csv_text(ref.time[::ref.ref_stride],
                                             {n: a[::ref.ref_stride] for n, a in ref.outputs.items()},
                                             ref.booleans).encode()}
    if ref.inputs:
        files[base + f"{m}_in.csv"] = csv_text(ref.time, ref.inputs, ref.booleans).encode()
    return files


def _fmu_check() -> str | None:
    return shutil.which("fmuCheck.linux64") or shutil.which("fmuCheck")


def write_model_dir(model_dir: Path, ref: Reference, fmi_type: str, version: str,
                    fmu: Path | None = None) -> None:
    """One ``<Model>/`` folder of the vendor layout (the FMU carries its LS-REF files);
    ``fmu``: the FMI 3.0 build of the same model instead of ``ref.fmu`` (same experiment and
    files; its results equal the FMI 2.0 FMU's bit for bit)."""
    from fmu_build.fmu import copy_with_extra

    model_dir.mkdir(parents=True, exist_ok=True)
    m = ref.model
    ls = ls_ref_files(ref)
    copy_with_extra(fmu or ref.fmu, model_dir / f"{m}.fmu", ls)
    (model_dir / f"{m}_ref.opt").write_text(ref_opt_text(ref))
    if fmu is not None:
        base = f"extra/{LS_REF}/"
        for name in (f"{m}_ref.csv", f"{m}_in.csv"):
            if base + name in ls:
                (model_dir / name).write_bytes(ls[base + name])
        (model_dir / "ReadMe.txt").write_text(
            f"{m} (FMI 3.0, x86_64-linux), exported by sip-cosim {version}: the FMI 3.0 build "
            f"of ../../../../../../2.0/{fmi_type}/linux64/sip-cosim/{version}/{m}/ (same experiment "
            f"and files; the FMI Cross-Check has no FMI 3.0 layout, this folder mirrors it).\n"
            f"Experiment: {ref.experiment}\nThe CSV columns name array elements as the FMI 2.0 "
            f"scalars do (q[1] is element 1 of the array q).\n"
            f"Reproduce (in a checkout of sip-cosim): cosim export --cross-check DIR --fmi 3\n")
        return
    base = f"extra/{LS_REF}/"
    (model_dir / f"{m}_ref.csv").write_bytes(ls[base + f"{m}_ref.csv"])
    if ref.inputs:
        (model_dir / f"{m}_in.csv").write_bytes(ls[base + f"{m}_in.csv"])
    kind = {"cs": "cs", "me": "me"}[fmi_type]
    h = ref.step_size
    inp = f" -i {m}_in.csv" if ref.inputs else ""
    cc = (f"#!/bin/sh\n# FMI Cross-Check rule 9.1.2: the FMU Compliance Checker on this FMU\n"
          f"cd \"$(dirname \"$0\")\"\nfmuCheck.linux64 -k {kind} -h {h!r} -s {ref.stop_time!r}"
          f"{inp} -o {m}_cc.csv -l 3 {m}.fmu > {m}_cc.log 2>&1\n")
    (model_dir / f"{m}_cc.sh").write_text(cc)
    checker = _fmu_check()
    cc_note = ("`" + f"{m}_cc.log` is its output." if checker else
               f"No FMU Compliance Checker was installed where this folder was written, so there "
               f"is no {m}_cc.log; run {m}_cc.sh to make it.")
    if checker:
        cmd = [checker, "-k", kind, "-h", repr(h), "-s", repr(ref.stop_time)]
        if ref.inputs:
            cmd += ["-i", f"{m}_in.csv"]
        cmd += ["-o", f"{m}_cc.csv", "-l", "3", f"{m}.fmu"]
        run = subprocess.run(cmd, cwd=model_dir, capture_output=True, text=True, timeout=600)
        (model_dir / f"{m}_cc.log").write_text(run.stdout + run.stderr)
    interface = {"cs": "Co-Simulation", "me": "Model Exchange"}[fmi_type]
    (model_dir / "ReadMe.txt").write_text(f"""{m} ({interface}, FMI 2.0, linux64), exported by sip-cosim {version}
(the spherical inverted pendulum on a KUKA LWR IV+ of the sip-cosim project).

Experiment: {ref.experiment}

{m}_ref.csv holds {len(ref.outputs)} outputs at {len(ref.time[::ref.ref_stride])} instants from 0 to {ref.stop_time} s;
{m}_ref.opt the options (StepSize = the communication step of the reference run).
{f"{m}_in.csv holds every input at the same instants (linear interpolation between rows)." if ref.inputs else "The FMU has no inputs."}
The FMU carries the same experiment and files under extra/{LS_REF}/ (FMI-LS-REF
{LS_REF_VERSION}: fmi-ls-manifest.xml -> experiments.xml -> {m}_ref.csv{f", {m}_in.csv" if ref.inputs else ""}).

Reproduce (in a checkout of sip-cosim): cosim export --cross-check DIR
Check the files: python -m fmpy.cross_check.validate_vendor_repo DIR
Check an importer: simulate {m}.fmu with {m}_in.csv and {m}_ref.opt, compare with {m}_ref.csv
(e.g. python -m fmpy.cross_check --fmus_dir DIR/fmus --simulate)

{m}_cc.sh is the FMU Compliance Checker call of rule 9.1.2. {cc_note}
""")


# ------------------------------------------------------------------ the experiments


def _stops(stop_time: float, h: float) -> int:
    return int(round(stop_time / h))


def _as_reference(model: str, fmu: Path, series, inst: str, md, *, fmi_types, stop_time,
                  experiment: str, ref_names: list[str] | None = None) -> Reference:
    ins = [v for v in md.modelVariables if v.causality == "input"]
    outs = [v for v in md.modelVariables if v.causality == "output"]
    booleans = frozenset(v.name for v in ins + outs if v.type == "Boolean")
    real_outs = [v.name for v in outs]
    chosen = ref_names or real_outs[:MAX_REF_COLUMNS]
    pick = {n: series.get(f"{inst}.{n}") for n in chosen}
    missing = [n for n, a in pick.items() if a is None]
    if missing:
        raise ExportError(f"{model}: the reference run did not record {missing}")
    inputs = {}
    for v in ins:
        a = series.get(f"{inst}.{v.name}")
        if a is None:   # unconnected input: its start value, as an importer would leave it
            a = np.full(len(series.time), float(v.start or 0.0))
        inputs[v.name] = a
    return Reference(model=model, fmu=fmu, fmi_types=fmi_types, stop_time=stop_time,
                     step_size=series.step_size, time=np.asarray(series.time, float),
                     outputs=pick, inputs=inputs, experiment=experiment, booleans=booleans)


def replay(fmu: Path, time: np.ndarray, inputs: dict[str, np.ndarray], names: list[str],
           h: float) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Step a Co-Simulation FMU alone at ``h`` with the recorded ``inputs`` (fmpy's FMU2Slave)
    and read ``names`` twice per step: ``before`` at t_k after the inputs of t_k are set (what
    the master sees in the loop), ``after`` at t_k+1 right after doStep(t_k, h), before the
    inputs of t_k+1 are set: what an importer that records after each step (fmpy's
    ``simulate_fmu``, the cross-check) sees. A sampled controller with direct feedthrough
    holds at t_k+1 the output of its sample at t_k (and a time-varying law such as the TVLQR
    its law at t_k+1 with the inputs of t_k)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    var = {v.name: v for v in md.modelVariables}
    unzip = extract(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="reference")
    reals_in = [n for n in inputs if var[n].type == "Real"]
    bools_in = [n for n in inputs if var[n].type == "Boolean"]
    reals_out = [n for n in names if var[n].type == "Real"]
    bools_out = [n for n in names if var[n].type == "Boolean"]
    vr = lambda ns: [var[n].valueReference for n in ns]  # noqa: E731

    def set_inputs(k):
        if reals_in:
            slave.setReal(vr(reals_in), [float(inputs[n][k]) for n in reals_in])
        if bools_in:
            slave.setBoolean(vr(bools_in), [bool(inputs[n][k] > 0.5) for n in bools_in])

    def get(into, k):
        for n, v in zip(reals_out, slave.getReal(vr(reals_out)) if reals_out else []):
            into[n][k] = v
        for n, v in zip(bools_out, slave.getBoolean(vr(bools_out)) if bools_out else []):
            into[n][k] = float(v)

    before = {n: np.zeros(len(time)) for n in names}
    after = {n: np.zeros(len(time)) for n in names}
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=float(time[0]))
        slave.enterInitializationMode()
        set_inputs(0)
        slave.exitInitializationMode()
        get(after, 0)
        for k in range(len(time)):
            set_inputs(k)
            get(before, k)
            if k + 1 < len(time):
                slave.doStep(currentCommunicationPoint=float(time[0] + k * h),
                             communicationStepSize=h)
                get(after, k + 1)
        slave.terminate()
        slave.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return before, after


def _record_all(inst: str, md) -> list:
    return [((inst, v.name), f"record[{inst}.{v.name}]") for v in md.modelVariables
            if v.causality in ("input", "output")]


def plant_reference(fmu: Path, stop_time: float = PLANT_STOP_TIME) -> Reference:
    """The plant open loop from its start state: inputs at their start values, default
    parameters, run by our master on the Co-Simulation interface (internal RK4)."""
    from fmpy import read_model_description

    from ..master import simulate
    from ..scenario import parse_scenario, resolve

    fmu = Path(fmu).resolve()
    md = read_model_description(str(fmu))
    s = parse_scenario(f'name = "reference-{fmu.stem}"\nstop_time = {stop_time!r}\n'
                       f'step_size = 0.001\nfmu_dir = "{fmu.parent}"\n'
                       f'[fmus.plant]\nfile = "{fmu.name}"\n',
                       source=str(fmu.parent / f"reference-{fmu.stem}.toml"))
    inputs = CONSTANT_INPUTS.get(fmu.stem, {})
    if inputs:
        s = replace(s, fmus={"plant": replace(s.fmus["plant"], parameters=dict(inputs))})
    s = replace(s, record=_record_all("plant", md), record_interval=1)
    series = simulate(resolve(s))
    q = [v.name for v in md.modelVariables if v.causality == "output" and v.name.startswith("q[")]
    return _as_reference(
        fmu.stem, fmu, series, "plant", md, fmi_types=("cs", "me"), stop_time=stop_time,
        ref_names=q[:MAX_REF_COLUMNS],
        experiment=(f"open loop from the start state: "
                    + "".join(f"{n} = {v!r} (constant), " for n, v in inputs.items())
                    + f"every {'other ' if inputs else ''}input at its start value (zero), "
                    f"default parameters, 0 to {stop_time} s; reference = the Co-Simulation "
                    f"interface (internal fixed-step RK4 at the default h_int) stepped at 1 ms "
                    f"by the sip-cosim master; the Model Exchange copy is checked against the "
                    f"same reference with the importer's own solver"))


def controller_references(fmu_dir: Path, models: list[str], scenario: str = DEFAULT_SCENARIO,
                          stop_time: float = CONTROLLER_STOP_TIME) -> dict[str, Reference]:
    """Each controller in its slot of the default scenario at its default parameters; its
    inputs and outputs at every step, recorded by our master."""
    from fmpy import read_model_description

    from ..master import simulate
    from ..scenario import load_scenario, resolve

    out = {}
    for model in models:
        inst = CONTROLLER_SLOTS[model]
        scenario_of = OWN_SCENARIO.get(model, scenario)
        base = load_scenario(scenario_of)
        fmu = (Path(fmu_dir) / f"{model}.fmu").resolve()
        md = read_model_description(str(fmu))
        stop = 10.0 if not any(v.causality == "input" for v in md.modelVariables) else stop_time
        fmus = dict(base.fmus)
        fmus[inst] = replace(base.fmus[inst], file=str(fmu), parameters={}, parameter_keys={},
                             parameter_files={})
        s = replace(base, fmus=fmus, stop_time=stop, record=_record_all(inst, md),
                    record_interval=1, metrics={}, optional_refs=frozenset())
        series = simulate(resolve(s, fmu_dir=fmu_dir))
        ref = _as_reference(
            model, fmu, series, inst, md, fmi_types=("cs",), stop_time=stop,
            experiment=(f"the scenario {scenario_of} (cosim/scenarios/{scenario_of}.toml) "
                        f"from 0 to {stop} s with this FMU as instance '{inst}' at its default "
                        f"parameters (the other instances as in the scenario), stepped at 1 ms "
                        f"by the sip-cosim master; {model}_in.csv holds the inputs it received "
                        f"at each step; {model}_ref.csv its outputs as an importer that records "
                        f"after each step reads them: at t_k+1 after doStep(t_k, 1 ms) with the "
                        f"inputs of t_k (the FMU replayed alone on those inputs)"))
        ref.loop_outputs = ref.outputs
        before, after = replay(fmu, ref.time, ref.inputs, list(ref.outputs), ref.step_size)
        ref.replay_before, ref.outputs = before, after
        out[model] = ref
    return out


def fused_reference(fmu_dir: Path, work: Path, scenario: str = DEFAULT_SCENARIO,
                    fmu: Path | None = None) -> Reference:
    """The whole default scenario fused into one FMU (``fmu``: one built before by
    ``cosim export SCENARIO --fmu``); the reference is `cosim run`'s."""
    from fmpy import read_model_description

    from ..master import simulate
    from ..scenario import load_scenario, resolve
    from .fused import build_fused

    s = load_scenario(scenario)
    resolved = resolve(s, fmu_dir=fmu_dir)
    fmu = Path(fmu) if fmu is not None else build_fused(resolved, Path(work) / f"{FUSED_NAME}.fmu")
    md = read_model_description(str(fmu))
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    want = [f"plant.q[{i}]" for i in range(1, 10)] + ["supervisor.phase"]
    chosen = [n for n in want if n in names][:MAX_REF_COLUMNS]
    recorded = [tuple(n.split(".", 1)) for n in chosen]
    s2 = replace(s, record=[(r, f"record[{r[0]}.{r[1]}]") for r in recorded], record_interval=1)
    series = simulate(resolve(s2, fmu_dir=fmu_dir))
    # the fused FMU's variables are "<instance>.<variable>": the recorded names as they are
    ins = [v for v in md.modelVariables if v.causality == "input"]
    inputs = {v.name: np.full(len(series.time), float(v.start or 0.0)) for v in ins}
    return Reference(
        model=FUSED_NAME, fmu=fmu, fmi_types=("cs",), stop_time=s.stop_time,
        step_size=series.step_size, time=np.asarray(series.time, float),
        outputs={n: series.get(n) for n in chosen}, inputs=inputs, ref_stride=10,
        booleans=frozenset(v.name for v in md.modelVariables if v.type == "Boolean"),
        experiment=(f"`cosim export {scenario} --fmu {FUSED_NAME}.fmu`: every component of the "
                    f"default scenario in one FMU, its parameters as start values, 0 to "
                    f"{s.stop_time} s; reference = `cosim run {scenario}` on the separate FMUs "
                    f"(equal to the fused FMU bit for bit at any multiple of Ts = 1 ms)"))


# ------------------------------------------------------------------ the export


def export_cross_check(out: Path, fmu_dir: Path, *, fused: bool = True,
                       models: list[str] | None = None, version: str | None = None,
                       scenario: str = DEFAULT_SCENARIO,
                       fused_fmu: Path | None = None,
                       fmu_dir3: Path | None = None) -> list[Path]:
    """Write the vendor layout into ``out`` (a new or empty folder; written under a temporary
    sibling and renamed at the end) and return the model folders. ``models``: a subset of the
    project's FMUs; ``fused``: add the fused loop (``fused_fmu``: that FMU, already exported
    from ``scenario``, instead of compiling it again). ``fmu_dir3``: also the FMI 3.0 builds
    of the same FMUs, with the same references, under ``fmus/3.0/{cs,me}/x86_64-linux/``."""
    from .. import __version__

    version = version or __version__
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ExportError(f"{out}: exists and is not an empty folder; the cross-check layout "
                          "is written into a new folder")
    fmu_dir = Path(fmu_dir)
    wanted = list(models) if models is not None else list(PLANTS) + list(CONTROLLER_SLOTS)
    unknown = [m for m in wanted if m not in PLANTS and m not in CONTROLLER_SLOTS]
    if unknown:
        raise ExportError(f"--cross-check: unknown FMUs {unknown}; the project's FMUs are "
                          f"{', '.join(PLANTS + tuple(CONTROLLER_SLOTS))}")
    absent = [m for m in wanted if not (fmu_dir / f"{m}.fmu").is_file()]
    absent += [f"{fmu_dir3}/{m}" for m in wanted
               if fmu_dir3 is not None and not (Path(fmu_dir3) / f"{m}.fmu").is_file()]
    if absent:
        raise ExportError(f"{fmu_dir}: no {', '.join(m + '.fmu' for m in absent)} (run cosim build)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
    try:
        refs = [plant_reference(fmu_dir / f"{m}.fmu") for m in wanted if m in PLANTS]
        refs += list(controller_references(
            fmu_dir, [m for m in wanted if m in CONTROLLER_SLOTS], scenario).values())
        if fused:
            refs.append(fused_reference(fmu_dir, tmp, scenario, fused_fmu))
        dirs = []
        for ref in refs:
            for kind in ref.fmi_types:
                d = tmp / "fmus" / "2.0" / kind / "linux64" / TOOL_NAME / version / ref.model
                write_model_dir(d, ref, kind, version)
                dirs.append(out / d.relative_to(tmp))
                if fmu_dir3 is not None and ref.model != FUSED_NAME:
                    from fmu_build.fmu import _platform_fmi3

                    d3 = (tmp / "fmus" / "3.0" / kind / _platform_fmi3() / TOOL_NAME / version
                          / ref.model)
                    write_model_dir(d3, ref, kind, version,
                                    fmu=Path(fmu_dir3) / f"{ref.model}.fmu")
                    dirs.append(out / d3.relative_to(tmp))
        (tmp / f"{FUSED_NAME}.fmu").unlink(missing_ok=True)
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return dirs
