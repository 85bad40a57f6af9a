"""A guess never buys an unstable root: a solve from a caller's guess (``model.solve(..., guess=z)``,
each warm step of ``follow_path``) whose root comes out UNSTABLE (the stability certificate
refutes it, or its det(d residual / d z) has the other sign than the reference) is solved again
on the cold path (``guess=None``), and the cold answer is returned whatever it is: CONVERGED and
certified, or the cold path's own honest status. Its ``strategy`` says so:
``COLD_RESOLVE + "+" + <the cold solve's strategy>``, e.g. "cold-resolve+fast-newton+load-continuation".

Only a root the guess itself bought is re-solved: the direct solve from the guess (strategy
"fast-newton") or a warm step's chord or full-solve stage. A guessed solve whose direct Newton
failed went on by the load ramp from the unloaded robot solved from zeros, which is the cold
path already; that answer is not solved a second time (``codegen.backend`` applies the rule,
on both backends).

What it does not catch: a guess can still land on a stable (certified) equilibrium that is not the
one the load path reaches; such a root is returned as CONVERGED (docs/solving.md).
"""

from __future__ import annotations

from .solution import Solution

#: The first word of ``Solution.strategy`` of a guessed solve answered by the cold path.
COLD_RESOLVE = "cold-resolve"


def cold_resolved(guessed: Solution, cold: Solution) -> Solution:
    """``cold`` (the solve with ``guess=None``) as the answer of the guessed solve ``guessed``:
    strategy "cold-resolve+<cold's strategy>", wall time and (where both count them) Newton
    iterations of the two solves together."""
    cold.strategy = f"{COLD_RESOLVE}+{cold.strategy}"
    cold.solve_time_s = float(cold.solve_time_s) + float(guessed.solve_time_s)
    if cold.iterations >= 0 and guessed.iterations >= 0:
        cold.iterations = int(cold.iterations) + int(guessed.iterations)
    return cold
