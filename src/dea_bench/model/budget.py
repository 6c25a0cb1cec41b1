"""A bound on the cost of the shooting solves, counted in ODE right-hand-side evaluations.

The full neo-Hookean solve is a handful of nested root searches over ODE integrations.
Some integrations are stiff (a pole that is nearly slack: thousands of times the usual
cost), so every solve runs under a budget: a count of right-hand-side evaluations,
deterministic (unlike a wall-clock limit) and charged by every integration inside it.
When it runs out, `BudgetExceeded` is raised from inside the integration; the solver
catches it and reports status "not_converged" with what it had reached.

Budgets nest: an inner budget charges every outer one, and stops at the first that runs
out. The active budget is a context variable, so cached helpers (limit points, folds)
need no extra argument and threads do not share a count.
"""

from __future__ import annotations

import contextvars
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

# Right-hand-side evaluations allowed per element of a full solve. A taut prediction
# costs 1e4-1e5 of them, a wrinkled one (the boundary search) up to ~2e5, the limit points
# they need (once per Phi^2) ~1e4 more. At 10-20 us each this bounds one element to 10-20 s.
DEFAULT_EVALUATIONS = 1_000_000


class BudgetExceeded(Exception):
    """Raised when a solve has spent its budget of right-hand-side evaluations."""

    def __init__(self, limit: int) -> None:
        super().__init__(f"budget of {limit:,} ODE right-hand-side evaluations spent")
        self.limit = limit


@dataclass
class Budget:
    """A count of right-hand-side evaluations: `used` of `limit`, charged to `parent` too."""

    limit: int
    used: int = 0
    parent: Budget | None = None

    def remaining(self) -> int:
        """Return the evaluations left here and in every enclosing budget."""
        left = self.limit - self.used
        return left if self.parent is None else min(left, self.parent.remaining())

    def charge(self, evaluations: int) -> None:
        """Add `evaluations` here and to every enclosing budget (no check: see `remaining`)."""
        budget: Budget | None = self
        while budget is not None:
            budget.used += evaluations
            budget = budget.parent

    def limiting(self) -> Budget:
        """Return the budget of the chain with the fewest evaluations left (for messages)."""
        if self.parent is None:
            return self
        outer = self.parent.limiting()
        return self if self.limit - self.used <= outer.limit - outer.used else outer


_active: contextvars.ContextVar[Budget | None] = contextvars.ContextVar("dea_bench_solve_budget", default=None)


@contextmanager
def limit(evaluations: int) -> Iterator[Budget]:
    """Run the block under a budget of `evaluations` right-hand-side evaluations."""
    if not (isinstance(evaluations, int) and evaluations > 0):
        raise ValueError(f"a solve budget must be a positive integer, got {evaluations!r}")
    budget = Budget(limit=evaluations, parent=_active.get())
    token = _active.set(budget)
    try:
        yield budget
    finally:
        _active.reset(token)


def active() -> Budget | None:
    """Return the innermost active budget, or None outside any `limit` block."""
    return _active.get()
