"""Sanitizer and fuzz tests of the FMUs' shipped sources (issue 14).

Each FMU's sources/ (the runtime, the API layer and the generated C) are compiled together with
fmi2_harness.c under AddressSanitizer and UndefinedBehaviorSanitizer (float-cast-overflow
included, no recovery: the first report ends the process). Any sanitizer report, a call doing
more model evaluations than the stated caps allow (counted, not timed), a status outside
fmi2OK..fmi2Error, a non-finite value returned with fmi2OK, a changed state after a failed step,
or an allocation left after fmi2FreeInstance fails the test.

- test_issue_case[N-FMU]: the issue's nine numbered defects, each a call sequence that failed
  on the runtime before the fix (test_cases_fail_on_the_runtime_before_the_fix, -m slow,
  rebuilds the harness with that runtime from git and checks it);
- test_random_call_sequences[FMU]: 2000 seeded random call sequences per FMU (10,000 with a
  different seed under -m slow). A failing sequence prints its seed; replay it with
  ``python tests/fuzz/sanitizer_build.py build/fmus/<FMU>.fmu --trace <seed>``.

Skipped, with the reason, when gcc or its sanitizer runtime is not installed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from sanitizer_build import Harness, build, find_gcc, sanitizer_report  # noqa: E402

GCC = find_gcc()
pytestmark = pytest.mark.skipif(
    GCC is None, reason="gcc with -fsanitize=address,undefined (libasan, libubsan) is not available")

# The five main FMUs of the thesis set-up (plants and controllers), Sensors and Supervisor both.
MAIN = ["SphericalPendulumRobot", "SphericalPendulumRobotElastic", "SwingUpLQR",
        "CascadeStabilizer", "Sensors", "Supervisor"]
OTHERS = ["SphericalPendulumCartesian", "SwingUpLQRExperiment", "Disturbance"]
DISCRETE = {"SwingUpLQR", "SwingUpLQRExperiment", "CascadeStabilizer", "Sensors", "Supervisor",
            "Disturbance"}

# Each numbered case on the main FMUs that had the defect: every pair fails on the runtime before
# the fix (test_cases_fail_on_the_runtime_before_the_fix). Case 1 is for the sampled
# controllers, 3 for the trajectory table, 7 for the RK4 plants; case 4 needs outputs that
# extreme inputs reach, case 5 a step that fails (states overflowing at inputs of +-1e308).
CASES = {
    1: ["CascadeStabilizer", "Sensors", "Supervisor", "SwingUpLQR"],
    2: MAIN,
    3: ["SwingUpLQR"],
    4: ["CascadeStabilizer", "SwingUpLQR"],
    5: ["CascadeStabilizer", "Sensors", "SphericalPendulumRobot", "SphericalPendulumRobotElastic"],
    6: MAIN,
    7: ["SphericalPendulumRobot", "SphericalPendulumRobotElastic"],
    8: MAIN,
    9: MAIN,
}
TITLES = {1: "unbounded sampling loop", 2: "float-to-integer conversions", 3: "data_at index",
          4: "non-finite outputs with fmi2OK", 5: "a failed step still counts", 6: "time overflow",
          7: "plant step length", 8: "FMU states leak", 9: "restored payloads trusted"}
SEQUENCES, SEQUENCES_SLOW = 2000, 10_000
TIMEOUT = 600  # s: a hang detector only; the caps themselves are checked by counting work
HANG = 60  # s: what counts as hanging on the runtime before the fix (any case takes < 10 s now)


@pytest.fixture(scope="session")
def harness(project_fmus):
    built: dict[str, Harness] = {}

    def get(name: str) -> Harness:
        if name not in built:
            built[name] = build(Path(project_fmus) / f"{name}.fmu", gcc=GCC)
        return built[name]

    return get


def _check(r: subprocess.CompletedProcess, what: str) -> None:
    assert not sanitizer_report(r.stderr), f"{what}: sanitizer report\n{r.stderr[-6000:]}"
    assert r.returncode != 3, f"{what}: work cap not kept\n{r.stderr[-3000:]}"
    assert r.returncode == 0, f"{what}: exit status {r.returncode}\n{r.stderr[-6000:]}"


@pytest.mark.parametrize("case, fmu", [(c, f) for c, fmus in CASES.items() for f in fmus],
                         ids=[f"{c}-{f}" for c, fmus in CASES.items() for f in fmus])
def test_issue_case(harness, case, fmu):
    r = harness(fmu).run("case", str(case), timeout=TIMEOUT)
    assert r.returncode != 77, f"case {case} ({TITLES[case]}) does not apply to {fmu}"
    _check(r, f"case {case} ({TITLES[case]}) on {fmu}")


def _fuzz(harness, fmu: str, seed: int, n: int) -> dict:
    r = harness(fmu).run("fuzz", str(seed), str(n), timeout=TIMEOUT)
    _check(r, f"{n} random sequences from seed {seed} on {fmu}")
    stats = json.loads(r.stdout.strip().splitlines()[-1])
    # the sequences reach deep enough to test something: steps that succeed and fail, restored
    # states, Discard and Error answers, and Model Exchange for the plants
    assert stats["sequences"] == n
    assert stats["ok_steps"] > 2 * n and stats["failed_steps"] > n // 2, stats
    assert stats["restores"] > n // 5 and stats["discards"] > 0 and stats["errors"] > n, stats
    if fmu not in DISCRETE:
        assert stats["me_sequences"] > n // 4, stats
    return stats


@pytest.mark.parametrize("fmu", MAIN)
def test_random_call_sequences(harness, fmu):
    _fuzz(harness, fmu, seed=1, n=SEQUENCES)


@pytest.mark.slow
@pytest.mark.parametrize("fmu", MAIN + OTHERS)
def test_random_call_sequences_long(harness, fmu):
    _fuzz(harness, fmu, seed=1_000_000, n=SEQUENCES_SLOW)


@pytest.mark.slow
@pytest.mark.parametrize("fmu", MAIN + OTHERS)
def test_issue_cases_on_every_fmu(harness, fmu):
    """The same promises on every FMU and case that applies (77: it does not, e.g. case 1 on a
    plant), including those that already held before the fix."""
    applied = 0
    for case in TITLES:
        r = harness(fmu).run("case", str(case), timeout=TIMEOUT)
        if r.returncode != 77:
            applied += 1
            _check(r, f"case {case} ({TITLES[case]}) on {fmu}")
    assert applied >= 5  # 2, 6, 8, 9 everywhere, and 1 or 7


# The last revision before the fix (the runtime of that commit is rebuilt into the harness).
BEFORE_FIX = "c18f37b"


@pytest.fixture(scope="session")
def harness_before_fix(project_fmus, tmp_path_factory):
    from sanitizer_build import CACHE, _runtime_from_git

    try:
        runtime = _runtime_from_git(BEFORE_FIX, tmp_path_factory.mktemp("runtime-before-fix"))
    except subprocess.CalledProcessError:
        pytest.skip(f"git revision {BEFORE_FIX} is not in this checkout")
    built: dict[str, Harness] = {}

    def get(name: str) -> Harness:
        if name not in built:
            built[name] = build(Path(project_fmus) / f"{name}.fmu", runtime_dir=runtime, gcc=GCC,
                                cache=CACHE.with_name("fuzz-before-fix"))
        return built[name]

    return get


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_cases_fail_on_the_runtime_before_the_fix(harness_before_fix, case):
    """Each case is a real test: with the runtime of BEFORE_FIX it fails (a sanitizer report,
    a broken promise or work done before a refusal) on every FMU it applies to."""
    for fmu in CASES[case]:
        try:
            r = harness_before_fix(fmu).run("case", str(case), timeout=HANG)
        except subprocess.TimeoutExpired:
            continue  # the defect itself (case 1: 10^9 samples of a stateless controller)
        assert r.returncode not in (0, 77), f"case {case} passes on {fmu} before the fix"


# ------------------------------------------------------------------ no shared mutable state

# Writable data the C start-up files put into every shared library, not ours; and libgcc's CPU
# feature record, filled once while the library is loaded (before any instance exists) for the
# resolver that picks the Jacobian's FMA clone (fmu_build/codegen.py, CPU_CLONES_HEADER).
CRT_SYMBOLS = {"completed.0", "__dso_handle", "__TMC_END__", "__cpu_model", "__cpu_features2"}


@pytest.mark.parametrize("fmu", MAIN + OTHERS)
def test_binaries_hold_no_writable_global_data(project_fmus, tmp_path, fmu):
    """The README's threading promise: instances share no mutable state. Every object symbol of
    the shipped binary in a writable section (.data, .bss) would be shared by all instances;
    the constant tables live in .rodata/.data.rel.ro (read-only after relocation)."""
    import shutil
    import zipfile

    objdump = shutil.which("objdump")
    if not objdump:
        pytest.skip("objdump (binutils) is not available")
    so = tmp_path / f"{fmu}.so"
    with zipfile.ZipFile(Path(project_fmus) / f"{fmu}.fmu") as zf:
        so.write_bytes(zf.read(f"binaries/linux64/{fmu}.so"))
    table = subprocess.run([objdump, "-t", str(so)], capture_output=True, text=True,
                           check=True).stdout
    objects = [line.split() for line in table.splitlines() if " O " in line]
    writable = {f[-1] for f in objects if f[-3] in (".data", ".bss")} - CRT_SYMBOLS
    read_only = {f[-1] for f in objects if f[-3] in (".rodata", ".data.rel.ro")}
    assert writable == set(), writable
    assert "rt_model_info" in read_only  # the table is found, so the check sees the symbols
