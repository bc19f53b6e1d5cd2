"""The benchmarks' C harnesses (benchmarks/<name>.c: FMI calls timed with no Python in the
loop), compiled once into build/bench with the FMUs' optimization level."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "build" / "bench"


def compile_harness(name: str) -> Path:
    """benchmarks/<name>.c compiled into build/bench/<name> (gcc -O2, against the runtime's
    FMI headers); rebuilt only when the source is newer than the executable."""
    exe = WORK / name
    src = ROOT / "benchmarks" / f"{name}.c"
    if not exe.exists() or exe.stat().st_mtime < src.stat().st_mtime:
        WORK.mkdir(parents=True, exist_ok=True)
        subprocess.run(["gcc", "-O2", "-o", str(exe), str(src), "-I", str(ROOT / "fmu_build" / "runtime"), "-ldl"],
                       check=True)
    return exe
