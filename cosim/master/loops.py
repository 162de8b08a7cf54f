"""Algebraic loops: cycles of direct feedthrough between components, found and solved by iteration.

An output that depends directly on an input (the FMU's ``ModelStructure``:
``<Outputs><Unknown dependencies=...>``) passes a change of that input on at once,
without a step. A ring of connections through such outputs is an algebraic loop:
at every communication point its values must agree with each other, and a master
that steps the components one after the other gives each of them a value that is
one step late instead.

Finding them (:func:`find_loops`): a graph whose nodes are the components'
variables; an edge for every connection (output to input) and, inside a component,
from each input to each output that depends on it. An output without a
``dependencies`` attribute depends on every input (FMI 2.0, section 2.2.8: what
OMSimulator assumes as well); ``dependencies=""`` means none. Every strongly
connected component of more than one variable is a loop.

The loops of initialization mode are found the same way from ``InitialUnknowns``
(``find_loops(..., initial=True)``; an output with ``initial="exact"`` depends on
nothing there).

Solving them (:class:`LoopSolver`): at every communication point, after every
component has stepped (the loops of initialization mode: after the initial exchange), the
values of the loop's connection sources ``x`` go round the loop once: each
component of the loop gets its inputs from the bus and its outputs are read back
(``fmi2SetReal``, ``fmi2GetReal``: no step), which gives ``G(x)``. The fixed point
``x = G(x)`` is the loop's solution. Fixed-point iteration first; where it does not
contract fast enough (the residual falls by less than half in an iteration, from the
third on), Newton's method on ``G(x) - x`` with a forward-difference Jacobian (one
evaluation per unknown), which solves a linear loop in one or two iterations whatever
its gain. Converged means ``max |G(x) - x| <= rtol max |G(x)| + atol``. A loop that
does not converge stops the run with :class:`AlgebraicLoopError`, naming the loop, the
time and the residual; what was recorded up to that point is kept.

An FMU whose outputs change only when it steps contributes nothing to a residual, so
a loop that only looks like one (outputs without declared dependencies) costs one
evaluation per step and changes no value.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Set, Tuple

import numpy as np

from cosim.errors import CosimError

__all__ = ["AlgebraicLoop", "AlgebraicLoopError", "LoopSolver", "LoopStatistics", "find_loops", "feedthrough",
           "LOOP_MODES", "DEFAULT_LOOP_TOLERANCE"]

#: what the master does with a loop: solve it by iteration, or leave it broken by the stepping order (a delay)
LOOP_MODES = ("iterate", "delay")
#: relative tolerance of a loop's residual
DEFAULT_LOOP_TOLERANCE = 1e-10
#: absolute floor of the tolerance (values near zero)
LOOP_ATOL = 1e-14
MAX_FIXED_POINT = 50
#: the connection types the bus carries (and so a loop's unknowns can be)
_CARRIED = ("Real", "Integer", "Boolean", "Enumeration")
MAX_NEWTON = 20


class AlgebraicLoopError(CosimError):
    """An algebraic loop did not converge at a communication point (names the loop, the time, the residual)."""

    def __init__(self, message: str, *, loop: "AlgebraicLoop", time: float, step_index: int, residual: float,
                 result=None):
        self.loop, self.time, self.step_index, self.residual = loop, time, step_index, residual
        super().__init__(message, result=result)


@dataclass(frozen=True)
class AlgebraicLoop:
    """One loop: its components (in stepping order) and the connections that close it."""

    components: Tuple[str, ...]
    #: ``"a.y -> b.u"`` for every connection inside the loop
    connections: Tuple[str, ...]
    #: components in the loop whose outputs declare no dependencies (so they are assumed to depend on every input)
    undeclared: Tuple[str, ...] = ()
    #: a loop of initialization mode (``InitialUnknowns``), not of the steps
    initial: bool = False

    def __str__(self) -> str:
        s = f"{'initialization ' if self.initial else ''}algebraic loop through {', '.join(self.components)} ({'; '.join(self.connections)})"
        if self.undeclared:
            s += (f"; {', '.join(self.undeclared)} declare{'s' if len(self.undeclared) == 1 else ''} no output "
                  "dependencies, so every output is taken to depend on every input")
        return s


@dataclass
class LoopStatistics:
    """How a loop was solved over a run."""

    points: int = 0             #: communication points solved
    evaluations: int = 0        #: evaluations of G (each sets and gets every component of the loop once)
    iterations: int = 0         #: fixed-point and Newton iterations in all
    max_iterations: int = 0     #: the most at one point
    newton_points: int = 0      #: points where fixed-point iteration gave way to Newton's method
    max_residual: float = 0.0   #: the largest accepted residual max |G(x) - x|

    def as_dict(self) -> Dict[str, float]:
        return dict(points=self.points, evaluations=self.evaluations, iterations=self.iterations,
                    max_iterations=self.max_iterations, newton_points=self.newton_points,
                    max_residual=self.max_residual)


def feedthrough(md, initial: bool = False) -> Tuple[Dict[str, Optional[Set[str]]], bool]:
    """The direct dependencies of a component's outputs on its inputs.

    Parameters
    ----------
    md : ModelDescription
        The FMI 2.0 view of the component's model description.
    initial : bool, optional
        In initialization mode (``InitialUnknowns``) instead of between steps (``Outputs``).
        An output with ``initial="exact"`` is no initial unknown: it depends on nothing there.

    Returns
    -------
    deps : dict
        Output name -> the names of the inputs it depends on, or ``None`` where the
        model description does not say (then: every input).
    undeclared : bool
        True when some output of a component with inputs is ``None``.
    """
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    listed = getattr(md, "initialUnknowns" if initial else "outputs", None) or []
    deps: Dict[str, Optional[Set[str]]] = {}
    for u in listed:
        if u.variable is None or u.variable.causality != "output":
            continue
        deps[u.variable.name] = None if u.dependencies is None else {d.name for d in u.dependencies
                                                                     if d.name in inputs}
    for v in md.modelVariables:  # an output the ModelStructure does not list
        if v.causality == "output" and v.name not in deps:
            deps[v.name] = set() if initial and v.initial == "exact" else None
    return deps, any(d is None for d in deps.values()) and bool(inputs)


def _sccs(succ: Mapping[str, Sequence[str]]) -> List[List[str]]:
    """Strongly connected components (Tarjan, iterative), in discovery order."""
    index: Dict[str, int] = {}
    low: Dict[str, int] = {}
    on: Set[str] = set()
    stack: List[str] = []
    out: List[List[str]] = []
    for root in succ:
        if root in index:
            continue
        work = [(root, iter(succ[root]))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(succ[w])))
                    advanced = True
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                scc = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    scc.append(w)
                    if w == v:
                        break
                out.append(scc)
    return out


def find_loops(order: Sequence[str], model_descriptions: Mapping[str, object], links,
               initial: bool = False) -> List[AlgebraicLoop]:
    """The algebraic loops of a system, between steps or (``initial``) in initialization mode.

    Parameters
    ----------
    order : sequence of str
        The components, in stepping order (the order the loop's components are listed and evaluated in).
    model_descriptions : mapping
        Component -> the model description the master uses (FMI 2.0 view).
    links : sequence of cosim.master.coupling.Link
        The checked connections.
    initial : bool, optional
        The loops of initialization mode (the FMUs' ``InitialUnknowns``), not those between steps.
    """
    succ: Dict[str, List[str]] = {}
    undeclared = set()

    def add(a: str, b: str) -> None:
        succ.setdefault(a, []).append(b)
        succ.setdefault(b, [])

    for comp in order:
        deps, missing = feedthrough(model_descriptions[comp], initial)
        if missing:
            undeclared.add(comp)
        inputs = [v.name for v in model_descriptions[comp].modelVariables if v.causality == "input"]
        for out, ins in deps.items():
            for i in (inputs if ins is None else sorted(ins)):
                add(f"{comp}\0{i}", f"{comp}\0{out}")
    connections = []
    for l in links:
        if l.source.component is None or l.target.component is None or l.type not in _CARRIED:
            continue
        a, b = f"{l.source.component}\0{l.source.name}", f"{l.target.component}\0{l.target.name}"
        add(a, b)
        connections.append((a, b, l))
    pos = {c: i for i, c in enumerate(order)}
    loops = []
    for scc in _sccs(succ):
        if len(scc) < 2:
            continue
        members = set(scc)
        comps = sorted({n.split("\0")[0] for n in scc}, key=pos.__getitem__)
        inside = [l for a, b, l in connections if a in members and b in members]
        loops.append(AlgebraicLoop(tuple(comps), tuple(f"{l.source} -> {l.target}" for l in inside),
                                   tuple(c for c in comps if c in undeclared), initial))
    loops.sort(key=lambda lp: pos[lp.components[0]])
    return loops


@dataclass
class LoopSolver:
    """Solves one loop at a communication point over the master's bus (see the module docstring).

    ``evaluate(k)`` sets the inputs of every component of the loop from the bus and reads
    its outputs back into the bus, in stepping order; ``slots`` are the bus positions of
    the loop's connection sources, the unknowns ``x``.
    """

    loop: AlgebraicLoop
    bus: np.ndarray
    slots: np.ndarray
    evaluate: Callable[[int], None]
    time_of: Callable[[int], float]
    rtol: float = DEFAULT_LOOP_TOLERANCE
    atol: float = LOOP_ATOL
    #: False when a connection of the loop is Integer or Boolean (no derivative to take: fixed point only)
    newton: bool = True
    stats: LoopStatistics = field(default_factory=LoopStatistics)

    def _g(self, x: np.ndarray, k: int) -> np.ndarray:
        self.bus[self.slots] = x
        self.evaluate(k)
        self.stats.evaluations += 1
        return self.bus[self.slots].copy()

    def _converged(self, g: np.ndarray, r: float) -> bool:
        return r <= self.rtol * float(np.max(np.abs(g))) + self.atol

    def solve(self, k: int) -> None:
        """Make the loop's values agree at communication point ``k`` (the bus holds them after)."""
        st = self.stats
        st.points += 1
        x = self.bus[self.slots].copy()
        previous = np.inf
        its = 0
        r = np.inf
        use_newton = False
        while its < MAX_FIXED_POINT:
            g = self._g(x, k)
            its += 1
            r = float(np.max(np.abs(g - x))) if np.all(np.isfinite(g)) else np.inf
            if self._converged(g, r):
                return self._done(its, r)
            if its >= 3 and not r < 0.5 * previous and self.newton:
                use_newton = True
                break
            previous = r
            x = g
        if use_newton:
            st.newton_points += 1
            for _ in range(MAX_NEWTON):
                g = self._g(x, k)
                its += 1
                f = g - x
                r = float(np.max(np.abs(f))) if np.all(np.isfinite(g)) else np.inf
                if self._converged(g, r):
                    return self._done(its, r)
                if not np.isfinite(r):
                    break
                n = len(x)
                jac = np.empty((n, n))
                for j in range(n):
                    d = 1.4901161193847656e-08 * max(abs(x[j]), 1.0)
                    xp = x.copy()
                    xp[j] += d
                    jac[:, j] = (self._g(xp, k) - g) / d
                try:
                    dx = np.linalg.solve(np.eye(n) - jac, f)
                except np.linalg.LinAlgError:
                    break
                x = x + dx
        st.iterations += its
        st.max_iterations = max(st.max_iterations, its)
        t = self.time_of(k)
        how = "fixed-point iteration and Newton's method" if use_newton else "fixed-point iteration"
        raise AlgebraicLoopError(
            f"the {self.loop} did not converge at t = {t!r} s (step {k}): {how} stopped after {its} iterations "
            f"with a residual of {r:.3g} (tolerance {self.rtol:g} relative). Check the loop's gain and signs, "
            "loosen the tolerance (loop_tolerance=, --loop-tolerance), or break the loop by a one-step delay "
            "(algebraic_loops='delay', --loops delay)",
            loop=self.loop, time=t, step_index=k, residual=r)

    def _done(self, its: int, r: float) -> None:
        st = self.stats
        st.iterations += its
        st.max_iterations = max(st.max_iterations, its)
        st.max_residual = max(st.max_residual, r)
