"""Compile an FMU's C sources into its shared library with the system C compiler."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

from .errors import BuildError

# Generated files larger than this are compiled at -O1: -O2/-O3 time grows much faster
# than the run time gained on straight-line CasADi code (DESIGN.md section 8).
LARGE_SOURCE_BYTES = 1_500_000


def find_compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise BuildError("no C compiler found (set CC or install gcc)")
    return cc


def compiler_version(cc: str) -> str:
    try:
        r = subprocess.run([cc, "--version"], capture_output=True, text=True, check=False)
        return r.stdout.splitlines()[0] if r.stdout else cc
    except OSError as e:
        raise BuildError(f"cannot run the C compiler {cc!r}: {e}") from e


def compile_shared_library(cc: str, src_dir: Path, c_files: list[str], so: Path,
                           opt_level: str) -> dict:
    """Compile the C files in parallel, then link; returns seconds per file."""
    base = ["-c", "-fPIC", "-fvisibility=hidden", "-std=c99"]
    jobs = []
    for f in c_files:
        src = src_dir / f
        opt = opt_level
        if src.stat().st_size > LARGE_SOURCE_BYTES and opt_level in ("-O2", "-O3", "-Ofast"):
            opt = "-O1"
        obj = so.parent / (f + ".o")
        err = open(so.parent / (f + ".err"), "w+")  # a file: a pipe could fill and block
        cmd = [cc, *base, opt, "-I", str(src_dir), str(src), "-o", str(obj)]
        jobs.append([f, obj, err, time.perf_counter(), subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=err), None])
    try:
        while any(j[5] is None for j in jobs):
            for j in jobs:
                if j[5] is None and j[4].poll() is not None:
                    j[5] = time.perf_counter() - j[3]
            time.sleep(0.005)
    except BaseException:  # Ctrl-C: stop the compilers before the caller removes their folder
        for j in jobs:
            if j[4].poll() is None:
                j[4].kill()
            j[4].wait()
            j[2].close()
        raise
    errors = []
    for f, _, err, _, pr, _ in jobs:
        err.seek(0)
        text = err.read()
        err.close()
        if pr.returncode != 0:
            errors.append(f"compiling {f} failed (exit {pr.returncode}):\n{text}")
    if errors:
        raise BuildError("\n".join(errors))
    cmd = [cc, "-shared", "-o", str(so), *[str(j[1]) for j in jobs], "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"linking {so.name} failed (exit {r.returncode}):\n{r.stderr}")
    return {j[0]: j[5] for j in jobs}
