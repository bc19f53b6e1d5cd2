"""The controller FMUs: each :class:`DiscreteLaw` as a Co-Simulation-only FMU definition.

- ``Sensors`` (quantization, offsets, D-T1 filter; every effect a parameter),
- ``SwingUpLQR`` / ``SwingUpLQRExperiment``: TVLQR (4.1) with the weights (5.1) / (6.4); the
  N = 2001 trajectory and its gains go into ``resources/`` as a table, one row per 1 ms,
- ``CascadeStabilizer`` (4.2; variants by parameter: simulation defaults, the experiment's
  gains and simplifications are parameter overrides in the scenario files),
- ``Supervisor`` (4.3), ``Disturbance`` (5.3).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from fmu_build.definition import DiscreteDefinition, Var
from fmu_build.model.parameters import ParameterSet, load_parameter_set

from . import weights as W
from .cascade_law import cascade_law
from .disturbance import disturbance_law
from .laws import DiscreteLaw
from .sensors import sensor_law
from .supervisor import supervisor_law
from .tvlqr import design_tvlqr
from .tvlqr_law import N_TABLE, tvlqr_law


# Units and self-contained descriptions of CascadeStabilizer signals that cascade_law.py
# declares without unit because their entries differ: dz = [r - r_d; d_eps] (4.20) mixes a
# position error (m) with the vector part of the orientation-error quaternion (dimensionless),
# dzd = J qd - zd_d a velocity (m/s) with an angular velocity (rad/s); the outer LQR gains map
# [q, qd, r - r0, rd, integral of r - r0] (rad, rad/s, m, m/s, m.s) to an acceleration (m/s2).
# Kept here, as metadata next to the FMU definitions, until they can move into the law's Signals.
_AXES = "xyz"
SIGNAL_METADATA = {
    "CascadeStabilizer": {
        **{f"e_z[{k}]": ("m", f"Cartesian position error r - r_d of the tool attachment point, "
                              f"{_AXES[k - 1]} in frame 0 [dz of 4.20, 5.6]") for k in (1, 2, 3)},
        **{f"e_z[{k}]": ("1", f"orientation error: vector part of the quaternion of R R_d^T, "
                              f"{_AXES[k - 4]} [d_eps of 4.20, 5.6]") for k in (4, 5, 6)},
        **{f"e_zd[{k}]": ("m/s", f"Cartesian velocity error of the tool attachment point, "
                                 f"{_AXES[k - 1]} in frame 0 [dzd of 5.7]") for k in (1, 2, 3)},
        **{f"e_zd[{k}]": ("rad/s", f"angular velocity error of the tool, {_AXES[k - 4]} in frame 0 "
                                   f"[dzd of 5.7]") for k in (4, 5, 6)},
        **{f"k_{a}[{k}]": (unit, f"outer LQR gain from {what} to the desired tool acceleration "
                                 f"{acc} [4.16{eq}]")
           for a, acc, eq, angle, axis in (("q9", "rdd_x", "a", "pendulum angle 2 (q[9])", "x"),
                                           ("q8", "rdd_y", "b", "pendulum angle 1 (q[8])", "y"))
           for k, (unit, what) in enumerate((("m/s2.rad", angle), ("m/s.rad", f"the rate of {angle}"),
                                             ("1/s2", f"the tool position error r_{axis} - r0_{axis}"),
                                             ("1/s", f"the tool velocity rd_{axis}"),
                                             ("1/s3", f"the integral of r_{axis} - r0_{axis}")), start=1)},
    },
}


def _with_metadata(name: str, variables: list[Var]) -> list[Var]:
    table = SIGNAL_METADATA.get(name, {})
    return [replace(v, unit=table[v.name][0], description=table[v.name][1]) if v.name in table else v
            for v in variables]


def law_definition(law: DiscreteLaw, table: np.ndarray | None = None, name: str | None = None,
                   description: str | None = None, input_starts: dict[str, float] | None = None) -> DiscreteDefinition:
    """The FMU definition of a law; ``table`` holds one row of ``law.w`` per sample;
    ``input_starts`` gives inputs start values (what an unconnected input reads)."""
    inputs = [replace(v, start=float(input_starts[v.name])) if input_starts and v.name in input_starts else v
              for v in law.inputs]
    has_table = law.w.numel() > 0
    if has_table and (table is None or table.ndim != 2 or table.shape[1] != law.w.numel()):
        raise ValueError(f"{law.name}: needs a table with {law.w.numel()} columns")
    return DiscreteDefinition(
        name=name or law.name, description=description or law.description,
        xd=law.xd, u=law.u, p=law.p, t=law.t, y=law.y, xd_next=law.xd_next, xd0=law.xd0,
        states=law.states, inputs=inputs, outputs=_with_metadata(name or law.name, law.outputs),
        parameters=_with_metadata(name or law.name, law.parameters),
        checks=law.checks, sample_time=law.Ts,
        data=law.w if has_table else None, data_values=table if has_table else None,
        data_row=law.w.numel() if has_table else 0)


def _measured_starts(pset: ParameterSet, pendulum=None, prefix: str = "q_meas") -> dict[str, float]:
    """Start values of measured-angle inputs: the robot at (3.22), the pendulum hanging or as
    given (an all-zero default would be the robot's singular stretched posture)."""
    q = pset.q0.copy()
    if pendulum is not None:
        q[7:] = pendulum
    return {f"{prefix}[{i + 1}]": float(v) for i, v in enumerate(q)}


def swingup_definition(pset: ParameterSet, trajectory, weights=W.TVLQR_SIMULATION,
                       name: str = "SwingUpLQR") -> DiscreteDefinition:
    """TVLQR along the trajectory; also outputs the desired q_d, qd_d, tau_d of the current row
    so that the master can record tracking errors without knowing the trajectory."""
    x_d = trajectory.x.T  # [N, 18]
    u_d = trajectory.tau.T  # [N, 7]
    design = design_tvlqr(trajectory.t, x_d, u_d, weights=weights, pset=pset)
    law = tvlqr_law(pset, t1=float(trajectory.t[-1]))
    assert law.w.numel() == N_TABLE
    law.y = ca.vertcat(law.y, law.w[:25])
    law.outputs = law.outputs + [Var(v.name, v.unit, v.description) for v in law.table_columns[:25]]
    return law_definition(law, design.table(), name=name, input_starts=_measured_starts(pset),
                          description=f"{law.description}; weights {weights.source if hasattr(weights, 'source') else ''}".strip("; "))


def controller_definitions(pset: ParameterSet | None = None, trajectory=None) -> dict[str, DiscreteDefinition]:
    """Every controller FMU definition; TVLQRs only when a trajectory is given."""
    pset = pset or load_parameter_set()
    upright = _measured_starts(pset, pendulum=(0.0, 0.0))
    defs = {
        "Sensors": law_definition(sensor_law(), input_starts=_measured_starts(pset, prefix="q")),
        "CascadeStabilizer": law_definition(cascade_law(pset), name="CascadeStabilizer", input_starts=upright),
        "Supervisor": law_definition(supervisor_law(pset), input_starts=upright),
        "Disturbance": law_definition(disturbance_law()),
    }
    if trajectory is not None:
        defs["SwingUpLQR"] = swingup_definition(pset, trajectory, W.TVLQR_SIMULATION, "SwingUpLQR")
        defs["SwingUpLQRExperiment"] = swingup_definition(pset, trajectory, W.TVLQR_EXPERIMENT, "SwingUpLQRExperiment")
    return defs
