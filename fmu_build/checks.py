"""Validity checks of a component's parameters: general conditions, ranges, positive definiteness.

A check is declared once and has two uses: the FMU evaluates it at the end of initialization
(fmi2ExitInitializationMode; a failed check gives fmi2Error and logs its message with the
offending value), and Python evaluates the same expressions on floats (a parameter set loaded
from TOML, :func:`sip_physics.parameters.check_params`). Every kind reduces to a list of
*conditions* ``(expr, message)`` that hold when ``expr > 0``, the form the runtime evaluates;
the reduction is exact (no tolerances such as ``p + 1e-300``):

- :class:`Check`: ``expr > 0``, or ``expr >= 0`` with ``strict=False`` (as
  ``expr + (expr >= 0) > 0``, which holds exactly when ``expr >= 0``);
- :class:`Range`: ``lo <= s <= hi`` of one parameter; the component also writes it as the
  parameter's min/max into modelDescription.xml (one declaration, the XML and the runtime check
  cannot disagree);
- :class:`PositiveDefinite`: a symmetric matrix (an inertia tensor), by Sylvester's criterion:
  every leading principal minor positive, each with its own message.

This module is a leaf (CasADi only): the physics (:mod:`sip_physics`) and the component
contract (:mod:`fmu_build.contract`) both use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# The smallest positive double: ``min=POSITIVE`` is the inclusive FMI form of "> 0", exactly.
POSITIVE = math.ulp(0.0)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


@dataclass(frozen=True)
class Check:
    """A general condition: holds when ``expr > 0`` (``strict=False``: ``expr >= 0``)."""

    expr: object  # casadi SX (symbolic) or float
    message: str
    strict: bool = True

    def conditions(self) -> list[tuple[object, str]]:
        """``(expr, message)`` pairs that hold when ``expr > 0``."""
        if self.strict:
            return [(self.expr, self.message)]
        return [(self.expr + (self.expr >= 0), self.message)]


def range_message(name: str, lo: float | None, hi: float | None) -> str:
    """What the FMU logs when ``name`` is outside [lo, hi]; the logged value is the signed
    distance to the violated bound (the parameter itself for the bounds 0 and POSITIVE)."""
    if lo is not None and hi is not None:
        return f"{name} must be between {_num(lo)} and {_num(hi)}"
    if lo == POSITIVE:
        return f"{name} must be positive"
    if lo == 0.0:
        return f"{name} must not be negative"
    return f"{name} must be >= {_num(lo)}" if lo is not None else f"{name} must be <= {_num(hi)}"


@dataclass(frozen=True)
class Range(Check):
    """``lo <= s <= hi`` (inclusive, FMI semantics; ``lo = POSITIVE`` is ``s > 0``) of the
    parameter ``name`` whose value is ``expr``; ``None`` is no bound."""

    expr: object = None
    message: str = ""
    strict: bool = True
    name: str = ""
    lo: float | None = None
    hi: float | None = None

    def __post_init__(self):
        if self.lo is None and self.hi is None:
            raise ValueError(f"Range of {self.name}: give lo, hi or both")
        if self.lo is not None and self.hi is not None and self.lo > self.hi:
            raise ValueError(f"Range of {self.name}: lo = {self.lo} > hi = {self.hi}")
        if not self.message:
            object.__setattr__(self, "message", range_message(self.name, self.lo, self.hi))

    def conditions(self) -> list[tuple[object, str]]:
        # (s - lo) + (s >= lo) > 0 holds exactly when s >= lo; p > 0 is p >= POSITIVE
        s, out = self.expr, []
        if self.lo == POSITIVE:
            out.append((s, self.message))
        elif self.lo is not None:
            out.append(((s - self.lo) + (s >= self.lo), self.message))
        if self.hi is not None:
            out.append(((self.hi - s) + (s <= self.hi), self.message))
        return out


def bounded(name: str, s, lo: float | None = None, hi: float | None = None) -> Range:
    return Range(expr=s, name=name, lo=lo, hi=hi)


def positive(s, name: str) -> Range:
    return Range(expr=s, name=name, lo=POSITIVE)


def nonnegative(s, name: str) -> Range:
    return Range(expr=s, name=name, lo=0.0)


def unit_interval(s, name: str) -> Range:
    """A blend weight: 0 <= s <= 1."""
    return Range(expr=s, name=name, lo=0.0, hi=1.0)


def _det(M: list[list[object]]) -> object:
    """Determinant by cofactor expansion along the first row (small matrices: n <= 3 here)."""
    n = len(M)
    if n == 1:
        return M[0][0]
    if n == 2:
        return M[0][0] * M[1][1] - M[0][1] * M[1][0]
    total = None
    for j in range(n):
        term = M[0][j] * _det([row[:j] + row[j + 1:] for row in M[1:]])
        total = term if total is None else (total + term if j % 2 == 0 else total - term)
    return total


def leading_minors(M: list[list[object]]) -> list[object]:
    """The leading principal minors det(M[:k, :k]), k = 1..n (Sylvester's criterion)."""
    return [_det([row[:k] for row in M[:k]]) for k in range(1, len(M) + 1)]


@dataclass(frozen=True)
class PositiveDefinite(Check):
    """The symmetric matrix ``matrix`` (nested lists of SX or floats) is positive definite:
    every leading principal minor is positive (Sylvester's criterion), each checked with the
    message ``"<name> must be positive definite (leading principal minor k = <formula> > 0)"``."""

    expr: object = None
    message: str = ""
    strict: bool = True
    name: str = ""
    matrix: tuple = ()
    minor_names: tuple[str, ...] = ()

    def conditions(self) -> list[tuple[object, str]]:
        M = [list(r) for r in self.matrix]
        names = self.minor_names or tuple(f"det of the leading {k}x{k} block" for k in range(1, len(M) + 1))
        return [(m, f"{self.name} must be positive definite (leading principal minor {k}: {names[k - 1]} > 0)")
                for k, m in enumerate(leading_minors(M), start=1)]


def conditions(checks) -> list[tuple[object, str]]:
    """Every check's conditions, in order."""
    return [c for chk in checks for c in chk.conditions()]
