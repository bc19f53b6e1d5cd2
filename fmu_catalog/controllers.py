"""The controller FMUs of the project: each law of :mod:`pyfmu_controllers` as the sampled
component its FMU is built from (Co-Simulation only).

- ``Sensors`` (quantization, offsets, D-T1 filter; every effect a parameter),
- ``SwingUpLQR`` / ``SwingUpLQRExperiment``: TVLQR (4.1) with the weights (5.1) / (6.4); the
  N = 2001 trajectory and its gains go into ``resources/`` as a table, one row per 1 ms,
- ``CascadeStabilizer`` (4.2; variants by parameter: simulation defaults, the experiment's
  gains and simplifications are parameter overrides in the scenario files),
- ``CascadeStabilizerNullspace``: the same law built with ``nullspace=True``, adding this
  project's null-space posture torque ``K_null``/``D_null``/``q_posture`` and the elbow
  repulsion ``k_q4_repulsion`` (off by default; docs/nullspace.md). A separate FMU so that the
  thesis's loop does not evaluate the projector,
- ``Supervisor`` (4.3), ``Disturbance`` (5.3),
- ``SupervisorCostToGo``: the hand-over from the cascade's region of attraction (this project),
- ``MeasurementImpairment`` / ``TorqueImpairment``: noise, delay and torque disturbances for the
  robustness protocol of ``cosim score`` (this project; pass-through by default).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca

from fmu_build.contract import Component, Table, Var
from sip_physics.parameters import ParameterSet, load_parameter_set
from pyfmu_controllers import weights as W
from pyfmu_controllers.cascade_law import cascade_law
from pyfmu_controllers.disturbance import disturbance_law
from pyfmu_controllers.impairments import measurement_impairment_law, torque_impairment_law
from pyfmu_controllers.sensors import sensor_law
from pyfmu_controllers.supervisor import supervisor_law
from pyfmu_controllers.tvlqr import design_tvlqr
from pyfmu_controllers.tvlqr_law import N_TABLE, tvlqr_law


def _measured_starts(pset: ParameterSet, pendulum=None, prefix: str = "q_meas") -> dict[str, float]:
    """Start values of measured-angle inputs: the robot at (3.22), the pendulum hanging or as
    given (an all-zero default would be the robot's singular stretched posture)."""
    q = pset.q0.copy()
    if pendulum is not None:
        q[7:] = pendulum
    return {f"{prefix}[{i + 1}]": float(v) for i, v in enumerate(q)}


LAG_HOLD_TIME_CONSTANTS = 20  # rows appended after t1 by the lag-matched reference: 20 T1 (e^-20 = 2e-9)
# the lag-matched TVLQR's `finished` (its t1 parameter's default) 5 T1 after the trajectory's end
# (assumed: the filtered velocities have settled to e^-5 = 0.7 % of their lag at t1, so the
# cascade (4.2) takes over from measured velocities that are the true ones; at t1 itself the
# hand-over transient was 3.1 deg in the nominal run with sensors, docs/physical-limit.md)
LAG_FINISH_TIME_CONSTANTS = 5


def lag_matched_table(table, T1: float = W.DT1_TIME_CONSTANT, Ts: float = W.TS,
                      exact_zoh: bool = False):
    """The TVLQR table with its velocity reference qd_d (columns 9..17) replaced by the Sensors
    FMU's D-T1 filter (6.2)-(6.3) of its q_d (:func:`pyfmu_controllers.sensors.dt1_filter`,
    started at rest), so that along the nominal trajectory the measured (filtered) velocity
    equals the reference and the feedback K (x_meas - x_d) is zero despite the filter's lag.
    The gains are left as designed on the true trajectory. ``ceil(20 T1 / Ts)`` rows are
    appended after the last one (q_d, tau_d, K held; qd_d the filter's decay to rest), so that
    the held last row (4.3) does not hold a nonzero filtered velocity."""
    import math

    import numpy as np

    from pyfmu_controllers.sensors import dt1_filter

    table = np.asarray(table, float)
    M = int(math.ceil(LAG_HOLD_TIME_CONSTANTS * T1 / Ts - 1e-9))
    out = np.vstack([table, np.repeat(table[-1:], M, axis=0)])
    out[:, 9:18] = dt1_filter(table[:, :9], Ts=Ts, T1=T1, exact_zoh=exact_zoh, extra_samples=M)
    return out


def swingup_definition(pset: ParameterSet, trajectory, weights=W.TVLQR_SIMULATION,
                       name: str = "SwingUpLQR", lag_matched: bool = False,
                       T1: float = W.DT1_TIME_CONSTANT, design=None) -> Component:
    """TVLQR along the trajectory; also outputs the desired q_d, qd_d, tau_d of the current row
    so that the master can record tracking errors without knowing the trajectory.
    ``lag_matched``: the table's qd_d is the D-T1-filtered q_d (time constant ``T1``, the
    Sensors FMU's default discretization; :func:`lag_matched_table`), the gains designed on the
    true trajectory, and the t1 parameter's default (``finished``, the supervisor's signal of
    4.3) 5 T1 after the trajectory's end; off (default): the true qd_d (the thesis's 4.8) and
    t1 = the trajectory's end. ``design``: :func:`design_tvlqr` of this trajectory and these
    weights when already computed (two FMUs around one trajectory share it)."""
    if design is None:
        design = design_tvlqr(trajectory.t, trajectory.x.T, trajectory.tau.T, weights=weights, pset=pset)
    t_end = float(trajectory.t[-1])
    if lag_matched:  # `finished` once the filter has settled (LAG_FINISH_TIME_CONSTANTS)
        t_end = round(t_end + round(LAG_FINISH_TIME_CONSTANTS * T1 / W.TS) * W.TS, 9)
    law = tvlqr_law(pset, t1=t_end)
    assert law.w.numel() == N_TABLE
    table = design.table()
    if lag_matched:
        table = lag_matched_table(table, T1=T1)
    if table.ndim != 2 or table.shape[1] != law.w.numel():
        raise ValueError(f"{name}: the TVLQR table has shape {table.shape}, needs {law.w.numel()} columns")
    source = getattr(weights, "source", "")
    return replace(
        law.with_inputs(_measured_starts(pset)), name=name,
        description=f"{law.description}; weights {source}".strip("; "),
        y=ca.vertcat(law.y, law.w[:25]),
        outputs=law.outputs + [Var(v.name, v.unit, v.description) for v in law.table.columns[:25]],
        table=Table(law.table.sym, law.table.columns, values=table, per_sample=True))


def controller_definitions(pset: ParameterSet | None = None, trajectory=None,
                           variants=()) -> dict[str, Component]:
    """Every controller FMU definition; TVLQRs only when a trajectory is given; ``variants``:
    TVLQRs around their own committed trajectories (``SwingUpLQRFast``: the free-final-time
    swing-up of :mod:`pyfmu_controllers.fast_swingup`, weights (5.1); ``SwingUpLQRSmooth``: the
    same with joint acceleration bounds, weights (5.1); ``SwingUpLQRSmoothLag``: that one with
    the lag-matched velocity reference of :func:`lag_matched_table`)."""
    pset = pset or load_parameter_set()
    upright = _measured_starts(pset, pendulum=(0.0, 0.0))
    defs = {
        "Sensors": sensor_law().with_inputs(_measured_starts(pset, prefix="q")),
        "CascadeStabilizer": cascade_law(pset).with_inputs(upright),
        "CascadeStabilizerNullspace": cascade_law(pset, nullspace=True).with_inputs(upright),
        "Supervisor": supervisor_law(pset).with_inputs(upright),
        "SupervisorCostToGo": supervisor_law(pset, rule="cost_to_go").with_inputs(upright),
        "Disturbance": disturbance_law(),
        "MeasurementImpairment": measurement_impairment_law().with_inputs(_measured_starts(pset, prefix="q_in")),
        "TorqueImpairment": torque_impairment_law(),
    }
    if trajectory is not None:
        defs["SwingUpLQR"] = swingup_definition(pset, trajectory, W.TVLQR_SIMULATION, "SwingUpLQR")
        defs["SwingUpLQRExperiment"] = swingup_definition(pset, trajectory, W.TVLQR_EXPERIMENT, "SwingUpLQRExperiment")
    if "SwingUpLQRFast" in variants:
        from pyfmu_controllers.fast_swingup import held_at_rest, load_fast_trajectory

        # the held last row at rest (static torque): the trajectory ends braking
        defs["SwingUpLQRFast"] = swingup_definition(pset, held_at_rest(load_fast_trajectory(pset), pset),
                                                    W.TVLQR_SIMULATION, "SwingUpLQRFast")
    smooth_names = [n for n in ("SwingUpLQRSmooth", "SwingUpLQRSmoothLag") if n in variants]
    if smooth_names:  # one trajectory and one TVLQR design; the lag-matched FMU only rewrites qd_d
        from pyfmu_controllers.fast_swingup import held_at_rest, load_smooth_trajectory

        smooth = held_at_rest(load_smooth_trajectory(pset), pset)
        design = design_tvlqr(smooth.t, smooth.x.T, smooth.tau.T, weights=W.TVLQR_SIMULATION, pset=pset)
        for n in smooth_names:
            defs[n] = swingup_definition(pset, smooth, W.TVLQR_SIMULATION, n,
                                         lag_matched=n == "SwingUpLQRSmoothLag", design=design)
    return defs
