"""Dependency graph of a system: Gauss-Seidel stepping order and algebraic loops.

Edges are connections; an edge is *direct* when the input it feeds is one
that an output of the receiving component depends on (declared in
``ModelStructure/Outputs``; an output without a ``dependencies`` attribute
depends on every input).  A cycle made only of direct edges is an algebraic
loop: at a communication point its outputs are defined only implicitly.

With ``declared_only=True`` only declared dependencies make an edge direct.
pythonfmu declares none, so every loop of plain pythonfmu FMUs is an
algebraic loop by the standard's default; one that is no loop with
``declared_only`` exists only through undeclared dependencies
(:func:`undeclared_only_loops`).
"""
from __future__ import annotations

import heapq
from typing import Sequence

from .errors import SystemValidationError
from .fmuinfo import FmuInfo
from .system import Connection

__all__ = ["stepping_order", "algebraic_loops", "undeclared_only_loops", "loop_connections"]


def stepping_order(
    names: Sequence[str],
    infos: dict[str, FmuInfo],
    connections: Sequence[Connection],
    *,
    label: str = "system",
    refuse_loops: bool = True,
    declared_only: bool = False,
) -> list[str]:
    """Gauss-Seidel stepping order of the components.

    Parameters
    ----------
    names : sequence of str
        Component names in system file order (breaks ties and cycles).
    infos : dict of str to FmuInfo
    connections : sequence of Connection
    label : str
        System name for messages.
    refuse_loops : bool
        True (default): an algebraic loop raises.  False: its members are
        stepped in file order (the caller iterates the loop, see
        :func:`algebraic_loops`).
    declared_only : bool
        Only declared output dependencies make a connection direct (see
        the module docstring).

    Returns
    -------
    list of str

    Raises
    ------
    SystemValidationError
        If a cycle consists only of direct-feedthrough connections (an
        algebraic loop); the message names the loop.
    """
    index = {n: i for i, n in enumerate(names)}
    # edges[b] = list of (a, connection, direct) for connections a -> b
    edges = _edges(infos, connections, declared_only)
    sources = {n for n in names if not any(e[1] == n for e in edges)}
    return _order(list(names), edges, index, sources, label if refuse_loops else None)


def _edges(infos, connections, declared_only=False) -> set[tuple[str, str, bool, Connection]]:
    edges: set[tuple[str, str, bool, Connection]] = set()
    for c in connections:
        a, b = c.start_element, c.end_element
        if a == b:
            continue
        direct = c.end_connector in infos[b].feedthrough_inputs(declared_only=declared_only)
        edges.add((a, b, direct, c))
    return edges


def algebraic_loops(
    names: Sequence[str],
    infos: dict[str, FmuInfo],
    connections: Sequence[Connection],
    *,
    declared_only: bool = False,
) -> list[list[str]]:
    """The algebraic loops of a system: groups of components, each group a
    strongly connected component of the graph of direct-feedthrough
    connections (members in file order; groups by first member).

    A component feeding itself through a direct input is a loop of one.
    ``declared_only``: see the module docstring.
    """
    index = {n: i for i, n in enumerate(names)}
    succ: dict[str, list[str]] = {n: [] for n in names}
    self_loops = set()
    for c in connections:
        a, b = c.start_element, c.end_element
        if a not in succ or b not in succ or c.end_connector not in infos[b].feedthrough_inputs(declared_only=declared_only):
            continue
        if a == b:
            self_loops.add(a)
        else:
            succ[a].append(b)
    groups = []
    for comp in _sccs(list(names), succ):
        if len(comp) > 1 or comp[0] in self_loops:
            groups.append(sorted(comp, key=index.__getitem__))
    return sorted(groups, key=lambda g: index[g[0]])


def undeclared_only_loops(
    names: Sequence[str],
    infos: dict[str, FmuInfo],
    connections: Sequence[Connection],
) -> list[list[str]]:
    """The algebraic loops that contain no loop through declared dependencies:
    loops only because some member's outputs declare no dependencies (and so,
    by the standard, depend on every input)."""
    declared = algebraic_loops(names, infos, connections, declared_only=True)
    return [g for g in algebraic_loops(names, infos, connections)
            if not any(set(d) <= set(g) for d in declared)]


def loop_connections(group: Sequence[str], connections: Sequence[Connection]) -> list[Connection]:
    """Connections between members of one loop group."""
    members = set(group)
    return [c for c in connections if c.start_element in members and c.end_element in members]


def _sccs(nodes: list[str], succ: dict[str, list[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative)."""
    idx: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in nodes:
        if root in idx:
            continue
        work = [(root, iter(succ[root]))]
        idx[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in idx:
                    idx[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(succ[w])))
                    break
                if w in on:
                    low[v] = min(low[v], idx[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == idx[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    out.append(comp)
    return out


def _order(nodes, edges, index, sources, label) -> list[str]:
    node_set = set(nodes)
    inner = {e for e in edges if e[0] in node_set and e[1] in node_set}
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b, _, _ in inner:
        succ[a].append(b)
    for n in nodes:
        succ[n].sort(key=index.__getitem__)
    comps = _sccs(sorted(nodes, key=index.__getitem__), succ)
    comp_of = {n: i for i, comp in enumerate(comps) for n in comp}
    indeg = [0] * len(comps)
    csucc: list[set[int]] = [set() for _ in comps]
    for a, b, _, _ in inner:
        ca, cb = comp_of[a], comp_of[b]
        if ca != cb and cb not in csucc[ca]:
            csucc[ca].add(cb)
            indeg[cb] += 1

    def key(i: int) -> tuple[int, int]:
        comp = comps[i]
        return (0 if all(n in sources for n in comp) else 1, min(index[n] for n in comp))

    heap = [(key(i), i) for i in range(len(comps)) if indeg[i] == 0]
    heapq.heapify(heap)
    order: list[str] = []
    while heap:
        _, i = heapq.heappop(heap)
        comp = sorted(comps[i], key=index.__getitem__)
        if len(comp) == 1:
            order.extend(comp)
        else:
            order.extend(_break_cycle(comp, inner, index, sources, label))
        for j in csucc[i]:
            indeg[j] -= 1
            if indeg[j] == 0:
                heapq.heappush(heap, (key(j), j))
    return order


def _break_cycle(comp, edges, index, sources, label) -> list[str]:
    members = set(comp)
    inside = {e for e in edges if e[0] in members and e[1] in members}
    # A component can be stepped first with last step's inputs if none of its
    # outputs depend on the inputs fed from inside the cycle.
    for n in comp:
        incoming = [e for e in inside if e[1] == n]
        if incoming and not any(e[2] for e in incoming):
            kept = {e for e in inside if e[1] != n}
            return _order(comp, kept, index, sources, label)
    non_direct = [e for e in inside if not e[2]]
    if not non_direct:
        if label is None:  # loops are iterated by the caller: file order
            return sorted(comp, key=index.__getitem__)
        raise SystemValidationError([_loop_message(comp, inside, index, label)])
    first = min(non_direct, key=lambda e: index[e[1]])[1]
    kept = {e for e in inside if not (e[1] == first and not e[2])}
    return _order(comp, kept, index, sources, label)


def _loop_message(comp, inside, index, label) -> str:
    # follow direct edges from the first-listed member until a node repeats
    succ: dict[str, list[tuple[str, Connection]]] = {}
    for a, b, _, c in sorted(inside, key=lambda e: (index[e[0]], index[e[1]], str(e[3]))):
        succ.setdefault(a, []).append((b, c))
    path: list[str] = []
    conns: list[Connection] = []
    n = comp[0]
    seen: dict[str, int] = {}
    while n not in seen:
        seen[n] = len(path)
        path.append(n)
        nxt, c = succ[n][0]
        conns.append(c)
        n = nxt
    loop = conns[seen[n]:]
    return (
        f"{label}: algebraic loop through direct-feedthrough components "
        f"{' -> '.join(path[seen[n]:] + [n])} ({'; '.join(str(c) for c in loop)}); "
        "Gauss-Seidel cannot step it (use algebraic_loops='iterate', algorithm='jacobi', or break the loop)"
    )
