"""What every planner returns: :class:`PlanResult` and the :class:`Attempt` records of its solve."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from quad_drake.planning.constraints import Violation


@dataclass(frozen=True)
class Attempt:
    """One solver run inside a solve (recorded by the solve loop)."""

    guess: str
    """Where it started: ``"caller"``, ``"default"``, a fallback's name or ``"refined"``."""
    nodes: int
    converged: bool
    status: str
    evaluations: int
    """Distinct points at which the planner's functions were evaluated."""
    solve_time_s: float


@dataclass
class PlanResult:
    """The outcome of a solve, the same fields whichever planner made it.

    ``success`` = the solver converged and the plan passed the dense check
    (:func:`quad_drake.planning.feasibility.dense_check`); ``feasible`` = it passed the dense check
    (usable even when the solver stopped before proving optimality). ``reference`` has
    ``duration``, ``flat(t)`` and ``states_inputs(t)``; None when no plan could be formed.
    ``timing`` splits ``solve_time_s`` into ``setup_s``, ``solver_s`` (inside SNOPT/IPOPT, our
    evaluations included), ``evaluations_s`` and ``dense_check_s``.
    """

    success: bool
    feasible: bool
    reference: object | None
    cost: float
    solve_time_s: float
    evaluations: int
    message: str
    worst: Violation
    solver: str
    status: str
    nodes: int
    refinements: int = 0
    attempts: list[Attempt] = field(default_factory=list)
    iterations: int | None = None
    """IPOPT's own iteration count when counted; else the function evaluations (Drake does not
    expose SNOPT's major iterations)."""
    timing: dict = field(default_factory=dict)
    start_time: float = 0.0
    """Where the reference's t = 0 falls on the mission clock (s): 0 for a first plan, the
    re-plan instant for a re-plan."""

    @classmethod
    def extending(cls, base: PlanResult, **extra):
        """A planner's own result type built from the solve loop's ``base`` and its ``extra`` fields."""
        return cls(**{f.name: getattr(base, f.name) for f in fields(PlanResult)}, **extra)

    @property
    def t_final(self) -> float:
        """The plan's flight time (s); NaN without a reference."""
        return self.reference.duration if self.reference is not None else float("nan")

    @property
    def worst_violation(self) -> float:
        return self.worst.value

    @property
    def worst_constraint(self) -> str:
        """``"constraint: row"`` of the worst violation ("" when there is none)."""
        if self.worst.constraint is None:
            return ""
        return f"{self.worst.constraint}: {self.worst.row}" if self.worst.row else self.worst.constraint

    @property
    def worst_time_s(self) -> float:
        return float("nan") if self.worst.time is None else self.worst.time
