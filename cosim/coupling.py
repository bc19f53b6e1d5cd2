"""How much delay Jacobi coupling adds to a scenario's feedback loops (DESIGN.md 3).

Under Jacobi every FMU's outputs are read before any input is set, so a value that passes
through a direct-feedthrough FMU (an output that depends on an input at the same instant,
ModelStructure/Outputs ``dependencies``) reaches the next FMU one communication step later
than under Gauss-Seidel. Along a feedback loop every such hop adds one step: N hops are N
steps of extra loop delay (plant -> sensors -> TVLQR -> supervisor -> plant: 3 hops, 3 ms at
1 ms). A controller designed for the undelayed loop, as every thesis controller is, may then
diverge, which is why ``cosim run --coupling jacobi`` refuses such loops unless asked to.
"""

from __future__ import annotations

from dataclasses import dataclass

from .graph import Feedthrough


@dataclass(frozen=True)
class LoopDelay:
    fmus: tuple[str, ...]   # the loop, first FMU repeated at the end is implied
    hops: tuple[str, ...]   # the direct-feedthrough FMUs on it (one step each under Jacobi)

    def describe(self, step_size: float | None = None) -> str:
        loop = " -> ".join(self.fmus + self.fmus[:1])
        n = len(self.hops)
        delay = f"{n} step{'s' * (n != 1)}"
        if step_size:
            delay += f" ({n * step_size * 1e3:.3g} ms)"
        return (f"the feedback loop {loop} passes {n} direct-feedthrough FMU"
                f"{'s' * (n != 1)} ({', '.join(self.hops)}), so under jacobi coupling "
                f"the feedback arrives {delay} late")


def _feeds(ft: Feedthrough, fmu: str, inputs: set[str], outputs: set[str]) -> bool:
    """Does any of ``outputs`` of ``fmu`` depend directly on any of ``inputs``?"""
    deps_of = ft.get(fmu, {})
    for o in outputs:
        deps = deps_of.get(o)  # missing or None: depends on every input
        if deps is None or deps & inputs:
            return True
    return False


def feedback_loops(connections, feedthrough: Feedthrough) -> list[LoopDelay]:
    """Every simple feedback loop between FMUs, with the feedthrough hops along it."""
    wires: dict[tuple[str, str], tuple[set[str], set[str]]] = {}  # (a, b): (a's outs, b's ins)
    for c in connections:
        if c.src[0] == c.dst[0]:
            continue
        outs, ins = wires.setdefault((c.src[0], c.dst[0]), (set(), set()))
        outs.add(c.src[1])
        ins.add(c.dst[1])
    succ: dict[str, list[str]] = {}
    for a, b in wires:
        succ.setdefault(a, []).append(b)
    nodes = sorted({n for ab in wires for n in ab})
    loops: list[LoopDelay] = []

    def walk(start: str, path: list[str]) -> None:
        for nxt in succ.get(path[-1], ()):
            if nxt == start:
                loops.append(_loop(path, wires, feedthrough))
            elif nxt not in path and nxt > start:  # each cycle once, from its smallest FMU
                walk(start, path + [nxt])

    for s in nodes:
        walk(s, [s])
    return loops


def _loop(path: list[str], wires, ft: Feedthrough) -> LoopDelay:
    hops = []
    n = len(path)
    for i, fmu in enumerate(path):
        ins = wires[(path[i - 1], fmu)][1]
        outs = wires[(fmu, path[(i + 1) % n])][0]
        if _feeds(ft, fmu, ins, outs):
            hops.append(fmu)
    return LoopDelay(tuple(path), tuple(hops))


def worst_jacobi_loop(resolved) -> LoopDelay | None:
    """The feedback loop of a resolved scenario with the most feedthrough hops (None: no
    loop gains delay under Jacobi)."""
    ft = {n: m.feedthrough for n, m in resolved.models.items()}
    loops = [lp for lp in feedback_loops(resolved.scenario.connections, ft) if lp.hops]
    return max(loops, key=lambda lp: (len(lp.hops), lp.fmus), default=None)
