"""Algebraic loops in the master (see :mod:`cosim.master`): fixed-point
iteration of a loop group at a communication point, and the message for
loops that exist only through undeclared output dependencies.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .errors import AlgebraicLoopError
from .graph import algebraic_loops, stepping_order, undeclared_only_loops
from .ports import real_output_slots

def _undeclared_message(label: str, loops: list[list[str]]) -> str:
    shown = "; ".join(" -> ".join(g + g[:1]) for g in loops)
    many = len(loops) > 1
    return (f"{label}: the loop{'s' if many else ''} {shown} exist{'' if many else 's'} only through undeclared "
            "output dependencies (an output without a 'dependencies' attribute depends on every input by the "
            "FMI standard, and pythonfmu declares none): Gauss-Seidel iterates "
            f"{'them' if many else 'it'} to a fixed point at every communication point (one sweep when there "
            "is no real feedthrough); declare the dependencies (ModelStructure/Outputs) to avoid this")


def plan_stepping(names: list[str], infos: dict, connections, label: str, algorithm: str,
                  mode: str) -> tuple[list[str], list[list[str]], list[list[str]] | None]:
    """Stepping order and loop groups of a system (see :mod:`cosim.master`).

    Returns ``(order, groups, undeclared)``: the components in stepping
    order, the algebraic loop groups (strongly connected components of the
    direct-feedthrough connections), and - Gauss-Seidel with ``mode="auto"``
    and loops - the loops that exist only through undeclared dependencies
    (to be iterated, with a warning), else None.  A loop that is refused
    raises :class:`~cosim.errors.SystemValidationError` naming it (from
    :func:`~cosim.graph.stepping_order`).
    """
    refuse = mode == "refuse" or (mode == "auto" and algorithm == "gauss-seidel")
    groups = algebraic_loops(names, infos, connections)
    undeclared = None
    if algorithm == "gauss-seidel" and mode == "auto" and groups:
        found = undeclared_only_loops(names, infos, connections)
        # raises, naming a loop through declared feedthrough, if there is one
        order = stepping_order(names, infos, connections, label=label, declared_only=True)
        undeclared = found
    elif algorithm == "gauss-seidel":
        order = stepping_order(names, infos, connections, label=label, refuse_loops=refuse)
    else:
        if refuse and groups:
            stepping_order(names, infos, connections, label=label)  # raises, naming the loop
        order = names
    return order, groups, undeclared


class Loops:
    """Mixin of :class:`~cosim.master.Simulation`: loop iteration."""

    def _loop_slots(self, group: Sequence[str]) -> np.ndarray:
        """Buffer slots of the Real outputs of a loop's members (the convergence test)."""
        return real_output_slots([self._by_name[n] for n in group])

    def _iterate_loop(self, group: Sequence[str], t: float) -> int:
        """Fixed-point sweeps over one algebraic loop at time t; returns sweeps."""
        idx = self._loop_idx[tuple(group)]
        members = [self._by_name[n] for n in group]
        buf = self._buf
        tol = self.loop_tolerance
        change = math.inf
        for sweep in range(1, self.loop_max_iterations + 1):
            before = buf[idx]  # fancy indexing: a copy
            for inst in members:
                self._write_inputs(inst, t)
                self._read_outputs(inst, t)
            after = buf[idx]
            scaled = np.abs(after - before) / (1.0 + np.abs(after))
            change = float(np.max(scaled, initial=0.0)) / tol if tol > 0 else (0.0 if np.all(scaled == 0) else math.inf)
            if change <= 1.0:
                return sweep
        err = AlgebraicLoopError(label=self.system.label, loop=group, time=t,
                                 iterations=self.loop_max_iterations, residual=change)
        err.result = self._make_result(complete=False)
        self.close()
        raise err
