"""A guess never buys an unstable root: a solve from a caller's guess (``model.solve(..., guess=z)``,
each warm step of ``follow_path``) whose root comes out UNSTABLE (the stability certificate
refutes it, or its det(d residual / d z) has the other sign than the reference) is solved again
on the cold path (``guess=None``), and the cold answer is returned whatever it is: CONVERGED and
certified, or the cold path's own honest status. Its ``strategy`` says so:
``COLD_RESOLVE + "+" + <the cold solve's strategy>``, e.g. "cold-resolve+load-continuation" (VM)
or "cold-resolve+fast-newton+load-continuation" (compiled).

Only a root the guess itself bought is re-solved (``bought_by_guess``): in the VM, the direct
Newton root from the guess (strategy "newton"). A guessed VM solve whose direct Newton failed, or
found a loaded root with the wrong det sign, already went on by the continuation from the cold
guess (``numerics.newton``: "a warm guess that fails falls back to the same continuation from the
cold guess"); that answer is not solved a second time. The compiled backend applies the same rule
to its warm step and guessed full solve (``codegen.backend``).

What it does not catch: a guess can still land on a stable (certified) equilibrium that is not the
one the load path reaches; such a root is returned as CONVERGED (docs/solving.md).
"""

from __future__ import annotations

from typing import Callable

from ..numerics.status import SolveStatus
from .solution import Solution

#: The first word of ``Solution.strategy`` of a guessed solve answered by the cold path.
COLD_RESOLVE = "cold-resolve"


def bought_by_guess(solution: Solution) -> bool:
    """Whether a VM solve from a guess returned an UNSTABLE root of direct Newton from that guess
    (strategy "newton"), i.e. a root the cold path was never asked for."""
    return solution.status is SolveStatus.UNSTABLE and solution.strategy == "newton"


def cold_resolved(guessed: Solution, cold: Solution) -> Solution:
    """``cold`` (the solve with ``guess=None``) as the answer of the guessed solve ``guessed``:
    strategy "cold-resolve+<cold's strategy>", wall time and (where both count them) Newton
    iterations of the two solves together."""
    cold.strategy = f"{COLD_RESOLVE}+{cold.strategy}"
    cold.solve_time_s = float(cold.solve_time_s) + float(guessed.solve_time_s)
    if cold.iterations >= 0 and guessed.iterations >= 0:
        cold.iterations = int(cold.iterations) + int(guessed.iterations)
    return cold


def solve_guarded(solve: Callable[..., Solution], actuation, loads, guess, robot) -> Solution:
    """``solve(actuation, loads, guess, robot)`` (a VM solve), answered by
    ``solve(actuation, loads, None, robot)`` when the guess bought an UNSTABLE root
    (``bought_by_guess``; module docstring)."""
    solution = solve(actuation, loads, guess, robot)
    if guess is None or not bought_by_guess(solution):
        return solution
    return cold_resolved(solution, solve(actuation, loads, None, robot))
