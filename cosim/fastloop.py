"""The master's stepping loop as a small C kernel (``cosim/fastloop.c``), built on first use.

:func:`load` compiles ``fastloop.c`` once with the C compiler (``$CC``, else ``gcc``/``cc``)
into a cache folder keyed by a hash of the source, the compiler and the flags, and loads it
with ctypes. The folder is ``$COSIM_KERNEL_DIR`` if set, else ``$XDG_CACHE_HOME/sip-cosim``
(``~/.cache/sip-cosim``), else a folder in the temporary directory. When there is no
compiler, compilation fails or the library does not match, :func:`load` returns None and
the master runs its Python loop; the reason is logged once (logger ``cosim.fastloop``, level
INFO) and kept in :func:`unavailable_reason`. ``COSIM_FAST=0`` in the environment turns the
kernel off.

:class:`Kernel` holds one run's plan: the exchange lists that :mod:`cosim.master` compiles
(the same tuples its generated Python functions call), the bus, the recording buffers, and
runs chunks of communication steps with one ctypes call each.
"""

from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from ctypes import POINTER, c_double, c_int, c_int64, c_void_p
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).with_name("fastloop.c")
VERSION = 4  # COSIM_KERNEL_VERSION in fastloop.c
FLAGS = ["-O2", "-shared", "-fPIC", "-ffp-contract=off", "-fno-fast-math"]
LISTS = ("exchange", "jacobi exchange", "recorded after the exchange", "doStep")

log = logging.getLogger("cosim.fastloop")

(OP_DIRECT, OP_SET_GATHER, OP_GET_SCATTER, OP_SET_GATHER_I, OP_GET_SCATTER_I, OP_SET_GATHER_B,
 OP_GET_SCATTER_B) = range(7)
OP_FMI3 = 8  # flag: an FMI 3.0 call (nValues in Op.spare; doStep with its out-arguments)
TERMINATE = 6  # COSIM_TERMINATE: fmi3DoStep asked to terminate the simulation


class Op(ctypes.Structure):
    _fields_ = [("code", c_int64), ("fn", c_void_p), ("comp", c_void_p), ("vr", c_void_p),
                ("n", c_int64), ("buf", c_void_p), ("idx", c_void_p), ("spare", c_int64)]


class Plan(ctypes.Structure):
    _fields_ = [("gs", POINTER(Op)), ("n_gs", c_int64),
                ("jac", POINTER(Op)), ("n_jac", c_int64),
                ("extra", POINTER(Op)), ("n_extra", c_int64),
                ("steps", POINTER(Op)), ("n_steps_ops", c_int64),
                ("bus", c_void_p), ("rec_idx", c_void_p), ("n_rec", c_int64),
                ("times", c_void_p), ("rec", c_void_p),
                ("t0", c_double), ("h", c_double), ("interval", c_int64), ("n_steps", c_int64),
                ("row", c_int64), ("k", c_int64), ("err_list", c_int64), ("err_op", c_int64),
                ("err_status", c_int64), ("finished", c_int64), ("ns", c_void_p)]


_lib: ctypes.CDLL | None = None
_reason: str | None = None
_tried = False


def unavailable_reason() -> str | None:
    """Why the kernel is not used (None if it is, or if :func:`load` was not called yet)."""
    return _reason


def _cache_dirs() -> list[Path]:
    dirs = []
    if os.environ.get("COSIM_KERNEL_DIR"):
        dirs.append(Path(os.environ["COSIM_KERNEL_DIR"]))
    xdg = os.environ.get("XDG_CACHE_HOME")
    dirs.append((Path(xdg) if xdg else Path.home() / ".cache") / "sip-cosim")
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    dirs.append(Path(tempfile.gettempdir()) / f"sip-cosim-{uid}")
    return dirs


def _compiler() -> tuple[str, str] | None:
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        return None
    try:
        r = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30,
                           check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    if r.returncode != 0:
        return None
    return cc, (r.stdout.splitlines() or [""])[0]


def _library_name(src: bytes, cc_version: str) -> str:
    key = hashlib.sha256(src + cc_version.encode() + " ".join(FLAGS).encode()
                         + platform.machine().encode() + sys.platform.encode()).hexdigest()
    ext = ".dll" if sys.platform == "win32" else (".dylib" if sys.platform == "darwin" else ".so")
    return f"cosim-kernel-{key[:16]}{ext}"


def _build() -> Path:
    """The compiled kernel (from the cache, or compiled now); raises RuntimeError."""
    if not SOURCE.is_file():
        raise RuntimeError(f"{SOURCE} is missing")
    cc = _compiler()
    if cc is None:
        raise RuntimeError("no working C compiler (set CC or install gcc)")
    src = SOURCE.read_bytes()
    name = _library_name(src, cc[1])
    errors = []
    for d in _cache_dirs():
        lib = d / name
        if lib.is_file():
            return lib
        try:
            d.mkdir(parents=True, exist_ok=True)
            tmp = d / f".{name}.{os.getpid()}.tmp"
            r = subprocess.run([cc[0], *FLAGS, "-o", str(tmp), str(SOURCE)],
                               capture_output=True, text=True, timeout=120, check=False)
            if r.returncode != 0:
                tmp.unlink(missing_ok=True)
                raise RuntimeError(f"{cc[0]} failed: {(r.stderr or r.stdout).strip()[:500]}")
            os.replace(tmp, lib)  # atomic: a concurrent build of the same source is harmless
            return lib
        except OSError as e:  # not writable: try the next folder
            errors.append(f"{d}: {e}")
    raise RuntimeError("no writable cache folder for the kernel: " + "; ".join(errors))


def load() -> ctypes.CDLL | None:
    """The kernel library, or None (the reason is logged once)."""
    global _lib, _reason, _tried
    if _tried:
        return _lib
    _tried = True
    if os.environ.get("COSIM_FAST", "1").strip().lower() in ("0", "false", "no", "off"):
        _reason = "disabled by COSIM_FAST=0"
    else:
        try:
            path = _build()
            lib = ctypes.CDLL(str(path))
            lib.cosim_run.argtypes = [c_void_p, c_int64, c_int64]
            lib.cosim_run.restype = c_int
            lib.cosim_kernel_version.restype = c_int
            lib.cosim_plan_size.restype = c_int64
            lib.cosim_op_size.restype = c_int64
            lib.cosim_clock_ns.argtypes = [c_int64]
            lib.cosim_clock_ns.restype = c_double
            if (lib.cosim_kernel_version() != VERSION
                    or lib.cosim_plan_size() != ctypes.sizeof(Plan)
                    or lib.cosim_op_size() != ctypes.sizeof(Op)):
                raise RuntimeError(f"{path} does not match cosim/fastloop.py")
            _lib = lib
            log.debug("C stepping kernel: %s", path)
        except Exception as e:  # noqa: BLE001 - any failure means: use the Python loop
            _reason = f"C stepping kernel unavailable, using the Python loop: {e}"
    if _lib is None:
        log.info("%s", _reason)
    return _lib


def reset() -> None:
    """Forget the result of :func:`load` (tests)."""
    global _lib, _reason, _tried
    _lib, _reason, _tried = None, None, False


def _fn_address(fn) -> int:
    return ctypes.cast(fn, c_void_p).value


def _ops(calls) -> ctypes.Array:
    """Op array from master's compiled call tuples
    ``(code, fn, comp, vr_addr, n, buf_addr, idx, buf, inst, label, n_values)``
    (``n_values``: None for FMI 2, the number of array elements for FMI 3)."""
    arr = (Op * max(len(calls), 1))()
    for o, call in zip(arr, calls):
        code, fn, comp, vr, n, ptr, idx, buf, _inst, _label, *rest = call
        n_values = rest[0] if rest else None
        if code in (1, 2, 3) and buf.dtype == np.uint8:  # FMI 3 Booleans (C bool)
            if n_values is None:
                raise ValueError("byte buffers are FMI 3 Booleans only")
            code = OP_GET_SCATTER_B if code == 2 else OP_SET_GATHER_B
        elif code == 2 and buf.dtype != np.float64:
            code = OP_GET_SCATTER_I
        elif code == 1 and buf.dtype != np.float64:
            code = OP_SET_GATHER_I
        if idx is not None:
            if idx.dtype != np.intp or not idx.flags.c_contiguous:
                raise ValueError("gather/scatter indices must be contiguous intp")
            if buf.dtype not in (np.float64, np.int32, np.uint8) or not buf.flags.c_contiguous:
                raise ValueError("buffers must be contiguous float64, int32 or uint8")
        if n_values is not None:
            code |= OP_FMI3
            o.spare = n_values
        o.code, o.fn, o.comp, o.vr, o.n = code, _fn_address(fn), comp, vr, n
        o.buf = ptr
        o.idx = idx.ctypes.data if idx is not None else None
    return arr


class Kernel:
    """One run's plan for the C loop; :meth:`run` does a chunk of steps."""

    def __init__(self, lib, gs, jac, extra, steps, bus: np.ndarray, rec_idx: np.ndarray,
                 times: np.ndarray, rec: np.ndarray, t0: float, h: float, interval: int,
                 n_steps: int, *, jacobi: bool, profile: bool = False):
        """``gs``/``jac``/``extra``: compiled call tuples; ``steps``: ``[(do_step, comp[, fmi])]``
        (``fmi``: 2, the default, or 3: the FMI version of the doStep signature)."""
        for a, dt in ((bus, np.float64), (times, np.float64), (rec, np.float64),
                      (rec_idx, np.intp)):
            if a.dtype != dt or not a.flags.c_contiguous:
                raise ValueError("kernel arrays must be C-contiguous")
        if rec.ndim != 2 or rec.shape[1] != rec_idx.size or rec.shape[0] != times.size:
            raise ValueError("record array does not match the record plan")
        self.lib = lib
        self._gs, self._jac, self._extra = _ops(gs), _ops(jac), _ops(extra)
        self._steps = (Op * max(len(steps), 1))()
        for o, (fn, comp, *fmi) in zip(self._steps, steps):
            o.fn, o.comp = _fn_address(fn), comp
            o.code = OP_FMI3 if fmi == [3] else 0
        self._arrays = (bus, rec_idx, times, rec, gs, jac, extra, steps)  # keep alive
        p = self.plan = Plan()
        p.gs, p.n_gs = self._gs, len(gs)
        if jacobi:
            p.jac, p.n_jac = self._jac, len(jac)
        else:  # the C loop tests jac == gs for "Gauss-Seidel at every step"
            p.jac, p.n_jac = self._gs, len(gs)
        p.extra, p.n_extra = self._extra, len(extra)
        p.steps, p.n_steps_ops = self._steps, len(steps)
        p.bus, p.rec_idx, p.n_rec = bus.ctypes.data, rec_idx.ctypes.data, rec_idx.size
        p.times, p.rec = times.ctypes.data, rec.ctypes.data
        p.t0, p.h, p.interval, p.n_steps = float(t0), float(h), int(interval), int(n_steps)
        p.row, p.k, p.err_list, p.finished = 0, 0, -1, 0
        self.n_profile = len(gs) + p.n_jac + len(extra) + len(steps) + 1
        self.ns = np.zeros((self.n_profile, 2), dtype=np.int64) if profile else None
        p.ns = self.ns.ctypes.data if profile else None
        self._ref = ctypes.byref(p)

    def profile(self) -> np.ndarray:
        """Nanoseconds spent in each op (order: gs, jac, extra, steps, record copy), less the
        clock's own cost per timed call."""
        clock = min(self.lib.cosim_clock_ns(20000) for _ in range(3))
        return np.maximum(self.ns[:, 0] - clock * self.ns[:, 1], 0.0)

    def run(self, k_begin: int, k_end: int) -> int:
        """Steps ``k_begin .. k_end - 1``; 0, or the status of the failing call (see
        ``plan.err_list``/``err_op``/``k``)."""
        return self.lib.cosim_run(self._ref, k_begin, k_end)
