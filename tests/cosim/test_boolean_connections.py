"""Boolean -> Boolean connections (issue 12): the supervisor's Boolean ``enable`` drives the
cascade's Boolean ``enable`` input and the TVLQR's ``finished`` the supervisor's, in the C
stepping kernel (cosim/fastloop.c, Booleans as fmi2Boolean int32 buffers) exactly as in the
Python loop, and the cascade sees the value the supervisor sent, sample by sample."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.master import simulate
from cosim.scenario import load_scenario, resolve


@pytest.fixture(scope="module")
def runs(project_fmus, tmp_path_factory):
    p = tmp_path_factory.mktemp("flags") / "flags.toml"
    p.write_text('system = "sip-loop"\nname = "flags"\nstop_time = 3.0\nremove = ["disturbance"]\n'
                 '[record]\nvariables = ["supervisor.enable", "cascade.enable", "cascade.active", '
                 '"swingup.finished", "supervisor.finished", "supervisor.phase"]\n')
    r = resolve(load_scenario(p), fmu_dir=project_fmus)
    for fmu, var in (("supervisor", "enable"), ("cascade", "enable"), ("swingup", "finished"),
                     ("supervisor", "finished")):
        assert r.variable(fmu, var).type == "Boolean", (fmu, var)
    return simulate(r, stop_time=3.0, fast=True), simulate(r, stop_time=3.0, fast=False), r


def test_c_kernel_and_python_loop_agree_bit_for_bit(runs):
    fast, slow, _ = runs
    assert fast.names == slow.names
    assert np.array_equal(fast.values, slow.values, equal_nan=True)


def test_the_flags_switch_and_arrive(runs):
    fast, _, r = runs
    enable = fast.get("supervisor.enable")
    assert set(np.unique(enable)) == {0.0, 1.0}            # a Boolean: off, then on
    k = int(np.argmax(enable > 0.5))
    assert 2.0 < fast.time[k] < 3.0 and np.all(enable[k:] == 1.0)  # latched after the switch (4.3)
    # the phase (an Integer) went 0 -> 1 (fading) before enable (from k_f + 1 on)
    phase = fast.get("supervisor.phase")
    assert set(np.unique(phase)) <= {0.0, 1.0, 2.0} and phase[k] >= 1.0 and phase[k - 2] == 0.0
    # what the supervisor sent is what the cascade read, and its Boolean state follows a
    # sample later (the integrators start in the first enabled sample)
    assert np.array_equal(fast.get("cascade.enable"), enable)
    active = fast.get("cascade.active")
    assert active[k] == 0.0 and np.all(active[k + 1:] == 1.0)
    finished = fast.get("swingup.finished")
    assert np.array_equal(fast.get("supervisor.finished"), finished)
    j = int(np.argmax(finished > 0.5))
    assert abs(fast.time[j] - 2.0) < 1.5e-3 and j < k  # t >= t1 = 2 s, before the switch
