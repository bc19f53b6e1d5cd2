"""Sanitizer fuzz test of the FMI 3.0 layer (fmu_build/runtime/fmi3.c) of the build/fmus3 FMUs.

fmi3_harness.c drives the FMI 3 entry points of one FMU's shipped sources, compiled under
AddressSanitizer and UndefinedBehaviorSanitizer (no recovery), with seeded random call
sequences (bad states, NULL pointers, wrong counts, unknown value references, array variables
with right and wrong nValues into buffers of exactly nValues, extreme and non-finite values,
corrupted, truncated, foreign or freed FMU states). It fails on any
sanitizer report or leak, a status outside fmi3OK..fmi3Error, an fmi3Error without a logged
error message, or a non-finite value returned with fmi3OK. The version-neutral core is fuzzed
through the FMI 2 harness (test_fuzz_fmi2.py). A failing sequence prints its seed; replay it
alone with ``build/fuzz/<FMU>-fmi3-<key>/harness build/fuzz/<FMU>-fmi3-<key>/resources/ fuzz
<seed> 1``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from sanitizer_build import HARNESS_FMI3_C, build, find_gcc, sanitizer_report  # noqa: E402

GCC = find_gcc()
pytestmark = pytest.mark.skipif(
    GCC is None, reason="gcc with -fsanitize=address,undefined (libasan, libubsan) is not available")
ROOT = Path(__file__).resolve().parents[2]
# a plant (ME and CS) and controllers with and without a data table; the large generated plant
# sources and the trajectory table (slow to load under ASan) go under -m slow
FAST = ["SphericalPendulumCartesian", "CascadeStabilizer", "Sensors"]
SLOW = ["SphericalPendulumRobot", "SwingUpLQR", "Supervisor", "Disturbance"]


def _fmu3(name: str) -> Path:
    from fmu_catalog.build import build_report

    out = ROOT / "build" / "fmus3"
    build_report(out, names=[name], fmi_version=3)
    return out / f"{name}.fmu"


@pytest.mark.parametrize("name, n", [*[(f, 2000) for f in FAST],
                                     *[pytest.param(f, 300, marks=pytest.mark.slow) for f in SLOW]])
def test_random_fmi3_call_sequences(name, n):
    h = build(_fmu3(name), gcc=GCC, harness=HARNESS_FMI3_C)
    r = h.run("fuzz", "1", str(n))
    assert not sanitizer_report(r.stderr), r.stderr[-3000:]
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    stats = json.loads(r.stdout.strip().splitlines()[-1])
    # the sequences reach the interesting paths, not only refusals
    assert stats["ok_doStep"] >= n // 20 and stats["ok_deserialize"] >= n // 20, stats
    # whole FMI 3 arrays were read and written (nValues = their elements)
    assert stats["ok_get_array"] >= n // 20 and stats["ok_set_array"] >= n // 100, stats
    assert stats["ok"] < stats["calls"]  # and bad calls were made
